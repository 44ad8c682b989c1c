"""``python -m exo_gym``: deprecated alias of ``exo-gym gait`` (kept for one release)."""

import sys

from . import gait_cli
from .command_line import deprecated_entry_point, run_command

if __name__ == "__main__":  # importing the module (the API reference does) runs nothing
    deprecated_entry_point("python -m exo_gym", "exo-gym gait")
    sys.exit(run_command(gait_cli, "exo-gym gait"))
