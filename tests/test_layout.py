"""The kernels' one declarative layout: every packed vector matches the objects it packs, the record's
named fields match its columns, and no offset is written anywhere else."""

import re
import threading
from pathlib import Path

import numpy as np
import pytest

from exo_gym.kernels import layout
from exo_gym.kernels.layout import EXO_PAR, LAYOUTS, MODEL, OPTIONS, RECORD, STATE, STATS, Layout
from exo_gym.kernels.rhs import _EXO
from exo_gym.model import BipedParams
from exo_gym.shaping import ShapingParams
from exo_gym.simulation import RECORD_COLUMNS, RECORD_FIELDS, SimOptions, simulate_step

from .source_tree import python_files, source

PACKAGE = Path(__file__).resolve().parents[1] / "exo_gym"


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_fields_tile_the_vector(name):
    lay = LAYOUTS[name]
    covered = np.zeros(lay.size, dtype=int)
    for f in lay.fields.values():
        covered[f.slice] += 1
        assert len(f.columns) == f.size
    assert np.all(covered == 1)  # contiguous, no overlap, no gap
    assert len(lay.columns) == lay.size


def test_kernel_offsets_are_plain_ints_from_the_layouts():
    # numba compiles module-level ints in as constants; a numpy integer or a float would not do
    consts = {k: v for k, v in vars(layout).items() if re.fullmatch(r"(P|X|Q|O|S|REC|N)_[A-Z_]+|NZ", k)}
    assert len(consts) > 30
    assert all(type(v) is int for v in consts.values()), consts
    assert layout.P_LF == MODEL.offset("lf") and layout.REC_LAM == RECORD.offset("lambda")
    assert layout.N_DYN == 2 * layout.NZ == STATE.offset("tau_h_sq")


def test_no_module_writes_an_offset_of_its_own():
    """The layouts are the only place offsets are defined, and nothing reads record columns by number."""
    offset_def = re.compile(r"^(P|X|Q|O|S|REC)_[A-Z_]+\s*(,|=)", re.MULTILINE)
    raw_column = re.compile(r"\.record\[:,\s*\d")
    for path in python_files("exo_gym"):
        text = source(path)
        if path.name != "layout.py":
            assert not offset_def.search(text), f"{path.relative_to(PACKAGE)} defines a kernel offset"
        assert not raw_column.search(text), f"{path.relative_to(PACKAGE)} reads a record column by number"


def test_model_vector_unpacks_to_the_biped():
    params = BipedParams(slope=0.03, lf=0.22, hip_mass=40.0)
    v = MODEL.unpack(params.pack())
    b, D = params.chain()
    assert (v["g"], v["slope"], v["la"], v["ls"], v["lt"], v["lf"]) == (
        params.g, params.slope, params.la, params.ls, params.lt, params.lf)
    assert v["m"] == pytest.approx(params.total_mass)
    np.testing.assert_array_equal(v["b"], b)
    np.testing.assert_array_equal(v["d"].reshape(6, 6), D)


def test_shaping_rows_unpack_to_the_settings():
    params = BipedParams()
    sp = ShapingParams(k=[[1.0, 1.0, 0.8, 1.2, 0.9], [1.0] * 5, [1.1, 1.0, 1.0, 1.0, 1.0]], mu=[1.0, 1.2, 1.0, 1.0, 0.9])
    rows = sp.pack(params)
    assert rows.shape == (3, EXO_PAR.size)
    firsts = []
    for ph in range(3):
        v = EXO_PAR.unpack(rows[ph])
        np.testing.assert_array_equal(v["ds"].reshape(5, 5), sp.scale(ph) - 1.0)
        firsts.append(v["first"])
    assert firsts == [2.0, 5.0, 0.0]  # heel: rows 0, 1 unscaled; flat: none scaled; toe: from row 0
    # beta = b(mu) - b is the potential's change, the same in every phase for one mu
    np.testing.assert_array_equal(EXO_PAR.unpack(rows[0])["beta"], EXO_PAR.unpack(rows[2])["beta"])
    assert np.any(EXO_PAR.unpack(rows[0])["beta"] != 0)


def test_options_vector_unpacks_to_the_options():
    params = BipedParams()
    v = OPTIONS.unpack(SimOptions(rtol=1e-5, u_max=30.0, record=False).pack(params))
    assert (v["rtol"], v["atol"], v["u_max"], v["record"]) == (1e-5, 1e-7, 30.0, 0.0)
    assert v["hip_min"] == pytest.approx(0.55 * params.leg_length)


def test_record_fields_name_the_columns(gait):
    r = simulate_step(gait.state)
    assert RECORD_COLUMNS == RECORD.columns and set(RECORD_FIELDS) == set(RECORD.fields)
    n = r.record.shape[0]
    for name in RECORD_FIELDS:
        block = r.field(name)
        cols = np.column_stack([r.column(c) for c in RECORD[name].columns])
        np.testing.assert_array_equal(block.reshape(n, -1), cols)
    np.testing.assert_array_equal(r.states, np.hstack([r.field("q"), r.field("dq")]))
    np.testing.assert_array_equal(r.field("lambda")[:, 2], r.column("lambda_phi"))
    # the record is the step: it starts at t = 0 and ends at heel strike with the pre-impact state
    assert r.times[0] == 0.0 and r.times[-1] == pytest.approx(r.duration)
    np.testing.assert_allclose(r.states[-1], r.state_pre, atol=1e-12)
    # the STATS block: n_evals counts six stages per integrator step plus the first evaluation of each phase
    assert r.n_evals >= 6 * (r.n_steps + r.n_rejected)


def test_step_statistics_are_the_stats_layout(gait):
    r = simulate_step(gait.state, exo=lambda q, dq, ph: np.array([0.0, 0.0, 80.0, 0.0, 0.0]),
                      options=SimOptions(u_max=50.0))
    assert STATS["u_abs_max"].size == r.u_abs_max.size == 5
    assert r.u_abs_max[2] == pytest.approx(50.0) and r.u_request_max[2] == pytest.approx(80.0)


def test_record_lookup_errors_name_the_problem(gait):
    r = simulate_step(gait.state)
    with pytest.raises(ValueError, match="no field 'torque'"):
        r.field("torque")
    with pytest.raises(ValueError, match="no column 'q9'"):
        r.column("q9")


def test_layout_rejects_bad_declarations_and_values():
    with pytest.raises(ValueError, match="declared twice"):
        Layout("x", [("a", 1), ("a", 2)])
    with pytest.raises(ValueError, match="size >= 1"):
        Layout("x", [("a", 0)])
    lay = Layout("x", [("a", 1), ("b", 3)])
    assert lay.columns == ("a", "b0", "b1", "b2")
    with pytest.raises(ValueError, match="field 'b' takes 3 values, got 2"):
        lay.pack(a=1.0, b=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"missing fields \['b'\]"):
        lay.pack(a=1.0)
    with pytest.raises(KeyError, match="no field 'c'"):
        lay.offset("c")
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        lay.unpack(np.zeros(3))
    v = lay.unpack(lay.pack(a=2.0, b=[1.0, 2.0, 3.0]))
    assert v["a"] == 2.0 and v["b"].tolist() == [1.0, 2.0, 3.0]


def test_exoskeleton_callback_is_scoped_to_the_call(gait):
    """The Python torque is installed for the kernel call only, per thread, and removed on error."""
    def bad(q, dq, ph):
        return np.zeros(3)

    with pytest.raises(ValueError, match="5 finite values"):
        simulate_step(gait.state, exo=bad)
    assert getattr(_EXO, "fn", None) is None
    seen = {}

    def worker():
        seen["fn"] = getattr(_EXO, "fn", "unset")

    def probe(q, dq, ph):
        if "fn" not in seen:
            t = threading.Thread(target=worker)
            t.start()
            t.join()
        return np.zeros(5)

    assert simulate_step(gait.state, exo=probe).ok
    assert seen["fn"] == "unset"  # another thread does not see this call's callback
    assert getattr(_EXO, "fn", None) is None
