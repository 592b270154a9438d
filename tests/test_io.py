"""Tests of pwl.io: the "pwl.packing" JSON format (docs/formats.md)."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pwl.errors import PwlInputError
from pwl.io import FORMAT_VERSION, load_packing, packing_from_dict, packing_to_dict, save_packing
from pwl.system.contacts import Wall
from pwl.system.packing import Box, Material, Packing


def make_packing(**over) -> Packing:
    """Three disks with awkward floats, disk-disk and wall contacts."""
    kw = dict(
        positions=np.array([[0.1 + 0.2, 1.0 / 3.0],
                            [2.0 ** -1074 * 7, 1e-300],
                            [-0.0, 2.5e2]]),
        radii=np.array([1.0 / 3.0, 5e-324, 123456789.123456789]),
        rattler=np.array([False, True, False]),
        box=Box(x_left=-1.0 / 7.0, x_right=1e17 + 3.0, y_bottom=-1e-310, y_top=1e300),
        material=Material(kn=1.0, kt=0.5, mu=0.1 + 0.2, mu_wall=0.0),
        pressure=1e-3,
        contacts_i=np.array([0, 0, 1, 2, 0], dtype=np.int64),
        contacts_j=np.array([1, int(Wall.LEFT), int(Wall.RIGHT), int(Wall.BOTTOM),
                             int(Wall.TOP)], dtype=np.int64),
        dn=np.array([-1.2e-3, 0.01, -0.0, 5e-324, -1.7976931348623157e308]),
        dt=np.array([1.0 / 3.0, 0.0, -2.2250738585072014e-308, 1e-7, -0.1 - 0.2]),
        meta={"seed": 42, "generator": "hand", "residual": 1e-17, "nested": {"a": [1, 2.5]}},
    )
    kw.update(over)
    return Packing(**kw)


def bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


def assert_same(p: Packing, q: Packing) -> None:
    for name in ("positions", "radii", "dn", "dt"):
        a, b = getattr(p, name), getattr(q, name)
        assert a.dtype == b.dtype == np.float64
        assert a.shape == b.shape
        assert np.array_equal(bits(a), bits(b)), name
    for name in ("rattler", "contacts_i", "contacts_j"):
        assert np.array_equal(getattr(p, name), getattr(q, name)), name
    assert q.rattler.dtype == bool
    assert q.contacts_i.dtype == q.contacts_j.dtype == np.int64
    for k in ("x_left", "x_right", "y_bottom", "y_top"):
        assert bits(getattr(p.box, k)) == bits(getattr(q.box, k))
    for k in ("kn", "kt", "mu", "mu_wall"):
        assert bits(getattr(p.material, k)) == bits(getattr(q.material, k))
    assert bits(p.pressure) == bits(q.pressure)
    assert p.meta == q.meta


# ----------------------------------------------------------------------------
# round trip
# ----------------------------------------------------------------------------

def test_round_trip_bit_for_bit(tmp_path):
    p = make_packing()
    path = tmp_path / "p.json"
    save_packing(p, path)
    q = load_packing(path)
    assert_same(p, q)
    # -0.0 keeps its sign
    assert math.copysign(1.0, q.positions[2, 0]) == -1.0
    assert math.copysign(1.0, q.dn[2]) == -1.0
    assert q.radii[1] == 5e-324
    # and saving again gives the same text
    path2 = tmp_path / "p2.json"
    save_packing(q, path2)
    assert path.read_text() == path2.read_text()


def test_file_is_valid_json_one_disk_per_line(tmp_path):
    p = make_packing()
    path = tmp_path / "p.json"
    save_packing(p, path)
    text = path.read_text()
    with open(path) as fh:
        doc = json.load(fh)
    assert doc["format"] == "pwl.packing"
    assert doc["version"] == FORMAT_VERSION
    lines = text.splitlines()
    assert sum(1 for ln in lines if ln.strip().startswith('{"x"')) == p.n_disks
    assert sum(1 for ln in lines if ln.strip().startswith('{"i"')) == p.n_contacts
    assert "NaN" not in text and "Infinity" not in text
    # no temporary file left behind
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.json"]


def test_walls_are_names_in_file_codes_in_memory(tmp_path):
    p = make_packing()
    d = packing_to_dict(p)
    assert [c["j"] for c in d["contacts"]] == [1, "left", "right", "bottom", "top"]
    path = tmp_path / "p.json"
    save_packing(p, path)
    doc = json.loads(path.read_text())
    assert [c["j"] for c in doc["contacts"]] == [1, "left", "right", "bottom", "top"]
    q = load_packing(path)
    assert q.contacts_j.tolist() == [1, -1, -2, -3, -4]
    assert q.contacts_j.tolist() == [1, Wall.LEFT, Wall.RIGHT, Wall.BOTTOM, Wall.TOP]


def test_dict_round_trip_and_types():
    p = make_packing()
    d = packing_to_dict(p)
    assert type(d["pressure"]) is float
    assert all(type(v) is float for disk in d["disks"] for k, v in disk.items() if k != "rattler")
    assert all(type(disk["rattler"]) is bool for disk in d["disks"])
    assert all(type(c["i"]) is int for c in d["contacts"])
    assert_same(p, packing_from_dict(d))


def test_numpy_meta_is_converted(tmp_path):
    p = make_packing(meta={"seed": np.int64(7), "x": np.float64(0.1),
                           "v": np.array([1.5, 2.5]), "ok": np.bool_(True), "t": (1, 2)})
    path = tmp_path / "p.json"
    save_packing(p, path)
    q = load_packing(path)
    assert q.meta == {"seed": 7, "x": 0.1, "v": [1.5, 2.5], "ok": True, "t": [1, 2]}


def test_missing_meta_and_rattler_default(tmp_path):
    d = packing_to_dict(make_packing())
    del d["meta"]
    for disk in d["disks"]:
        del disk["rattler"]
    q = packing_from_dict(d)
    assert q.meta == {}
    assert q.rattler.tolist() == [False, False, False]


def test_no_contacts(tmp_path):
    p = make_packing(contacts_i=np.zeros(0, np.int64), contacts_j=np.zeros(0, np.int64),
                     dn=np.zeros(0), dt=np.zeros(0))
    path = tmp_path / "p.json"
    save_packing(p, path)
    q = load_packing(path)
    assert q.n_contacts == 0 and q.dn.shape == (0,)
    assert_same(p, q)


def test_integers_accepted_for_floats():
    d = packing_to_dict(make_packing())
    d["pressure"] = 1
    d["box"]["x_left"] = -1
    q = packing_from_dict(d)
    assert q.pressure == 1.0 and type(q.pressure) is float
    assert q.box.x_left == -1.0


def test_disk_pair_with_i_greater_than_j_is_swapped():
    d = packing_to_dict(make_packing())
    d["contacts"][0]["i"], d["contacts"][0]["j"] = 1, 0
    q = packing_from_dict(d)
    assert (q.contacts_i[0], q.contacts_j[0]) == (0, 1)
    assert q.dn[0] == -1.2e-3 and q.dt[0] == 1.0 / 3.0


def test_atomic_overwrite(tmp_path):
    path = tmp_path / "p.json"
    save_packing(make_packing(), path)
    p2 = make_packing(pressure=2.0)
    save_packing(p2, path)
    assert load_packing(path).pressure == 2.0
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.json"]


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), n=st.integers(1, 6))
def test_round_trip_hypothesis(tmp_path, data, n):
    x_left = data.draw(st.floats(-1e300, 1e300))
    x_right = data.draw(st.floats(x_left, 1e300).filter(lambda v: v > x_left))
    y_bottom = data.draw(st.floats(-1e300, 1e300))
    y_top = data.draw(st.floats(y_bottom, 1e300).filter(lambda v: v > y_bottom))
    xs = data.draw(st.lists(st.floats(x_left, x_right), min_size=n, max_size=n))
    ys = data.draw(st.lists(st.floats(y_bottom, y_top), min_size=n, max_size=n))
    rs = data.draw(st.lists(st.floats(0.0, exclude_min=True, allow_infinity=False),
                            min_size=n, max_size=n))
    rat = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
    bodies = [(i, j) for i in range(n) for j in range(i + 1, n)]
    bodies += [(i, w) for i in range(n) for w in (-1, -2, -3, -4)]
    pairs = data.draw(st.lists(st.sampled_from(bodies), unique=True, max_size=12))
    m = len(pairs)
    dn = data.draw(st.lists(finite, min_size=m, max_size=m))
    dt = data.draw(st.lists(finite, min_size=m, max_size=m))
    p = Packing(positions=np.array([xs, ys], dtype=np.float64).T.copy(),
                radii=np.array(rs, dtype=np.float64), rattler=np.array(rat, dtype=bool),
                box=Box(x_left, x_right, y_bottom, y_top),
                material=Material(kn=data.draw(st.floats(0.0, 1e300, exclude_min=True)),
                                  kt=data.draw(st.floats(0.0, 1e300)),
                                  mu=data.draw(st.floats(0.0, 1e300)),
                                  mu_wall=data.draw(st.floats(0.0, 1e300))),
                pressure=data.draw(st.floats(0.0, 1e300, exclude_min=True)),
                contacts_i=np.array([a for a, _ in pairs], dtype=np.int64),
                contacts_j=np.array([b for _, b in pairs], dtype=np.int64),
                dn=np.array(dn, dtype=np.float64), dt=np.array(dt, dtype=np.float64),
                meta={"f": data.draw(finite)})
    path = tmp_path / "h.json"
    save_packing(p, path)
    assert_same(p, load_packing(path))


# ----------------------------------------------------------------------------
# rejections: each rule raises PwlInputError naming the field
# ----------------------------------------------------------------------------

def good_doc() -> dict:
    return packing_to_dict(make_packing())


def rejects(doc, field: str, *words: str) -> PwlInputError:
    with pytest.raises(PwlInputError) as info:
        packing_from_dict(doc)
    err = info.value
    assert field in str(err), str(err)
    assert err.field.startswith(field) or field in err.field, (err.field, str(err))
    for w in words:
        assert w in str(err), str(err)
    assert err.fix, "every error carries a fix hint"
    return err


def load_rejects(tmp_path, text: str, field: str, *words: str) -> PwlInputError:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(PwlInputError) as info:
        load_packing(path)
    err = info.value
    assert field in str(err), str(err)
    for w in words:
        assert w in str(err), str(err)
    return err


def test_reject_not_json(tmp_path):
    load_rejects(tmp_path, '{"format": "pwl.packing", ', "bad.json", "not valid JSON")


def test_reject_not_utf8(tmp_path):
    path = tmp_path / "bad.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(PwlInputError, match="bad.json"):
        load_packing(path)


def test_reject_missing_file(tmp_path):
    with pytest.raises(PwlInputError, match="nope.json"):
        load_packing(tmp_path / "nope.json")


def test_reject_not_an_object(tmp_path):
    rejects([1, 2, 3], "(document)", "JSON object")
    load_rejects(tmp_path, "[1, 2]", "(document)", "JSON object")


def test_reject_wrong_format():
    d = good_doc()
    d["format"] = "pwl.run"
    rejects(d, "format", "pwl.packing")


def test_reject_missing_keys():
    for key in ("format", "version", "pressure", "box", "material", "disks", "contacts"):
        d = good_doc()
        del d[key]
        rejects(d, key, "missing")
    d = good_doc()
    del d["box"]["y_top"]
    rejects(d, "box.y_top", "missing")
    d = good_doc()
    del d["material"]["mu_wall"]
    rejects(d, "material.mu_wall", "missing")
    d = good_doc()
    del d["disks"][1]["r"]
    rejects(d, "disks[1].r", "missing")
    d = good_doc()
    del d["contacts"][2]["dt"]
    rejects(d, "contacts[2].dt", "missing")


def test_reject_unknown_keys():
    d = good_doc()
    d["disks"][0]["ratler"] = True
    rejects(d, "disks[0].ratler", "unknown")
    d = good_doc()
    d["extra"] = 1
    rejects(d, "extra", "unknown")


def test_reject_version_too_new():
    d = good_doc()
    d["version"] = 7
    err = rejects(d, "version", "version too new: file has 7, this pwl reads <= 1", "upgrade pwl")
    assert err.field == "version"


def test_version_checked_before_other_keys():
    d = {"format": "pwl.packing", "version": 7, "something": "new"}
    rejects(d, "version", "too new")


@pytest.mark.parametrize("bad", ["1", 1.0, True, None, 0, -1])
def test_reject_bad_version(bad):
    d = good_doc()
    d["version"] = bad
    rejects(d, "version")


@pytest.mark.parametrize("field,setter", [
    ("pressure", lambda d: d.__setitem__("pressure", "1e-3")),
    ("box.x_left", lambda d: d["box"].__setitem__("x_left", None)),
    ("box", lambda d: d.__setitem__("box", [0, 1, 0, 1])),
    ("material.kt", lambda d: d["material"].__setitem__("kt", [0.5])),
    ("material", lambda d: d.__setitem__("material", "steel")),
    ("disks", lambda d: d.__setitem__("disks", {"x": 0})),
    ("disks[2]", lambda d: d["disks"].__setitem__(2, [0, 0, 1])),
    ("disks[0].x", lambda d: d["disks"][0].__setitem__("x", "0.3")),
    ("disks[1].y", lambda d: d["disks"][1].__setitem__("y", True)),
    ("contacts", lambda d: d.__setitem__("contacts", None)),
    ("contacts[0]", lambda d: d["contacts"].__setitem__(0, "0-1")),
    ("contacts[0].i", lambda d: d["contacts"][0].__setitem__("i", 0.0)),
    ("contacts[0].i", lambda d: d["contacts"][0].__setitem__("i", False)),
    ("contacts[0].j", lambda d: d["contacts"][0].__setitem__("j", 1.0)),
    ("contacts[0].j", lambda d: d["contacts"][0].__setitem__("j", None)),
    ("contacts[1].dn", lambda d: d["contacts"][1].__setitem__("dn", "0.01")),
    ("contacts[1].dt", lambda d: d["contacts"][1].__setitem__("dt", None)),
    ("meta", lambda d: d.__setitem__("meta", [1, 2])),
])
def test_reject_wrong_types(field, setter):
    d = good_doc()
    setter(d)
    rejects(d, field)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
@pytest.mark.parametrize("where", [
    "pressure", "box.x_right", "material.kn", "disks[1].r", "disks[0].x",
    "contacts[0].dn", "contacts[3].dt", "meta.residual",
])
def test_reject_non_finite_from_file(tmp_path, literal, where):
    if where == "meta.residual" and literal == "1e400":
        pytest.skip("1e400 parses to inf, same path as Infinity")
    text = (tmp_path / "src.json")
    save_packing(make_packing(), text)
    doc = json.loads(text.read_text())
    parts = where.replace("[", ".").replace("]", "").split(".")
    obj = doc
    for p in parts[:-1]:
        obj = obj[int(p)] if p.isdigit() else obj[p]
    obj[parts[-1]] = "__BAD__"
    raw = json.dumps(doc).replace('"__BAD__"', literal)
    err = load_rejects(tmp_path, raw, where, "finite")
    assert err.field == where
    assert "bad.json" in str(err)


def test_reject_non_finite_dict():
    d = good_doc()
    d["contacts"][4]["dn"] = float("nan")
    rejects(d, "contacts[4].dn", "finite")
    d = good_doc()
    d["disks"][2]["y"] = float("-inf")
    rejects(d, "disks[2].y", "finite")
    d = good_doc()
    d["box"]["y_top"] = 10 ** 400  # a JSON integer too large for a float
    rejects(d, "box.y_top", "finite")


@pytest.mark.parametrize("r", [0, 0.0, -0.0, -1.0, -5e-324])
def test_reject_bad_radius(r):
    d = good_doc()
    d["disks"][1]["r"] = r
    rejects(d, "disks[1].r", "> 0")


@pytest.mark.parametrize("key,value,words", [
    ("kn", 0.0, "> 0"), ("kn", -1.0, "> 0"),
    ("kt", -1e-9, ">= 0"), ("mu", -0.5, ">= 0"), ("mu_wall", -1.0, ">= 0"),
])
def test_reject_bad_material(key, value, words):
    d = good_doc()
    d["material"][key] = value
    rejects(d, f"material.{key}", words)


def test_material_zero_allowed():
    d = good_doc()
    d["material"].update(kt=0.0, mu=0.0, mu_wall=0.0)
    packing_from_dict(d)


@pytest.mark.parametrize("p", [0.0, -1e-3])
def test_reject_bad_pressure(p):
    d = good_doc()
    d["pressure"] = p
    rejects(d, "pressure", "> 0")


def test_reject_inverted_walls():
    d = good_doc()
    d["box"]["x_left"], d["box"]["x_right"] = d["box"]["x_right"], d["box"]["x_left"]
    rejects(d, "box.x_right")
    d = good_doc()
    d["box"]["x_right"] = d["box"]["x_left"]
    rejects(d, "box.x_right")
    d = good_doc()
    d["box"]["y_top"] = d["box"]["y_bottom"] - 1.0
    rejects(d, "box.y_top")


@pytest.mark.parametrize("axis,value,field", [
    ("x", -1.0, "disks[0].x"), ("x", 1e18, "disks[0].x"),
    ("y", -1.0, "disks[0].y"), ("y", 1e301, "disks[0].y"),
])
def test_reject_centre_outside_box(axis, value, field):
    d = good_doc()
    d["disks"][0][axis] = value
    rejects(d, field, "outside the box")


def test_centre_on_wall_is_allowed():
    d = good_doc()
    d["disks"][0]["x"] = d["box"]["x_left"]
    d["disks"][0]["y"] = d["box"]["y_top"]
    packing_from_dict(d)


@pytest.mark.parametrize("i", [3, -1, 100])
def test_reject_contact_i_out_of_range(i):
    d = good_doc()
    d["contacts"][1]["i"] = i
    rejects(d, "contacts[1].i", "out of range")


def test_reject_contact_i_wall_name():
    d = good_doc()
    d["contacts"][1]["i"] = "left"
    rejects(d, "contacts[1].i", "integer")


@pytest.mark.parametrize("j", [3, -1, -4, 99])
def test_reject_contact_j_out_of_range(j):
    d = good_doc()
    d["contacts"][0]["j"] = j
    rejects(d, "contacts[0].j", "out of range")


@pytest.mark.parametrize("j", ["Left", "front", "", "wall"])
def test_reject_unknown_wall_name(j):
    d = good_doc()
    d["contacts"][0]["j"] = j
    rejects(d, "contacts[0].j", "unknown wall name")


def test_reject_self_contact():
    d = good_doc()
    d["contacts"][0]["j"] = d["contacts"][0]["i"]
    rejects(d, "contacts[0].j", "i == j")


def test_reject_duplicate_pairs():
    d = good_doc()
    d["contacts"].append({"i": 0, "j": 1, "dn": 0.0, "dt": 0.0})
    rejects(d, "contacts[5]", "duplicate", "contacts[0]")
    d = good_doc()
    d["contacts"].append({"i": 1, "j": 0, "dn": 0.0, "dt": 0.0})  # same pair, reversed
    rejects(d, "contacts[5]", "duplicate")
    d = good_doc()
    d["contacts"].append({"i": 0, "j": "left", "dn": 0.0, "dt": 0.0})
    rejects(d, "contacts[5]", "duplicate")


def test_same_disk_different_walls_is_fine():
    d = good_doc()
    d["contacts"].append({"i": 0, "j": "bottom", "dn": 0.0, "dt": 0.0})
    packing_from_dict(d)


@pytest.mark.parametrize("bad", [0, 1, "false", None, "yes"])
def test_reject_rattler_not_bool(bad):
    d = good_doc()
    d["disks"][2]["rattler"] = bad
    rejects(d, "disks[2].rattler", "true or false")


def test_reject_empty_disks():
    d = good_doc()
    d["disks"] = []
    d["contacts"] = []
    rejects(d, "disks", "empty")


def test_reject_duplicate_json_keys(tmp_path):
    text = json.dumps(good_doc())
    text = text.replace('"pressure": 0.001', '"pressure": 0.001, "pressure": 2.0')
    load_rejects(tmp_path, text, "pressure", "twice")


def test_save_refuses_nan(tmp_path):
    p = make_packing(dn=np.array([np.nan, 0.0, 0.0, 0.0, 0.0]))
    path = tmp_path / "p.json"
    with pytest.raises(PwlInputError, match=r"contacts\[0\]\.dn"):
        save_packing(p, path)
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


def test_save_refuses_invalid_packing(tmp_path):
    p = make_packing(radii=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(PwlInputError, match=r"disks\[1\]\.r"):
        save_packing(p, tmp_path / "p.json")
    assert list(tmp_path.iterdir()) == []


def test_save_refuses_nan_meta(tmp_path):
    p = make_packing(meta={"residual": float("nan")})
    with pytest.raises(PwlInputError, match="meta.residual"):
        save_packing(p, tmp_path / "p.json")


def test_loaded_doc_not_mutated():
    d = good_doc()
    d["contacts"][0]["i"], d["contacts"][0]["j"] = 1, 0
    before = copy.deepcopy(d)
    packing_from_dict(d)
    assert d == before
