"""The codeless USD schema of warpgut.schema: every warpgut: attribute a scene or an output stage carries is one
the schema declares, with its type, on a prim that has the schema's API applied; a schema-1 scene (the motility
table as JSON) reads as the typed one does."""

import json
from pathlib import Path

import numpy as np
import pytest

from warpgut import schema
from warpgut.errors import InputError
from warpgut.output import RunUSD
from warpgut.stomach.author import paper_scene
from warpgut.stomach.scene import (
    DIGESTA_ATTRS,
    MOTILITY_ATTRS,
    SOLID_ATTRS,
    STOMACH_ATTRS,
    WORLD_ATTRS,
    read_scene,
    write_scene,
)


def _warpgut_attrs(stage):
    """(prim, attribute) of every authored warpgut: attribute of the stage."""
    for prim in stage.Traverse():
        for a in prim.GetAuthoredAttributes():
            if a.GetName().startswith("warpgut:"):
                yield prim, a


def test_the_schema_declares_every_attribute_the_scene_reader_knows():
    declared = schema.declared()
    by_api = {"WarpgutSceneAPI": WORLD_ATTRS, "WarpgutStomachAPI": STOMACH_ATTRS,
              "WarpgutDigestaAPI": DIGESTA_ATTRS, "WarpgutSolidMaterialAPI": set(SOLID_ATTRS)}
    for api, known in by_api.items():
        assert set(declared[api]) == set(known), api
    assert declared["WarpgutRunAPI"] == {"warpgut:time": "double"}
    assert declared["WarpgutColourFieldAPI"] == {"warpgut:colourField": "token"}
    assert len(MOTILITY_ATTRS) == 13


@pytest.mark.parametrize("shared", [False, True])
def test_written_scene_attributes_are_the_schemas_typed_and_applied(tmp_path, shared):
    from pxr import Usd

    scene = paper_scene("eb_ts0025", dx=4e-3, end_time=0.1)
    path = write_scene(scene, tmp_path / "eb.usda", stomach_file=tmp_path / "antrum.usda" if shared else None)
    declared = {n: (api, t) for api, attrs in schema.declared().items() for n, t in attrs.items()}
    seen = set()
    stage = Usd.Stage.Open(path)
    for prim, a in _warpgut_attrs(stage):
        api, typ = declared[a.GetName()]
        assert prim.HasAPI(api), (prim.GetPath(), api)
        assert not a.IsCustom() and str(a.GetTypeName()) == typ, (prim.GetPath(), a.GetName())
        seen.add(a.GetName())
    assert set(MOTILITY_ATTRS) <= seen and "warpgut:motility" not in seen and "warpgut:kind" in seen
    back = read_scene(path)
    assert back.motility_table() == scene.motility_table()


def test_a_schema_1_scene_with_json_motility_reads_as_the_typed_one(tmp_path):
    from pxr import Sdf, Usd

    scene = paper_scene("ep_ys100", dx=4e-3, end_time=0.1)
    typed = read_scene(write_scene(scene, tmp_path / "typed.usda"))
    stage = Usd.Stage.Open(write_scene(scene, tmp_path / "old.usda"))
    st = stage.GetPrimAtPath("/World/Stomach")
    for attr in MOTILITY_ATTRS:
        st.RemoveProperty(attr)
    st.CreateAttribute("warpgut:motility", Sdf.ValueTypeNames.String).Set(json.dumps(scene.motility_table().to_dict()))
    stage.GetPrimAtPath("/World").GetAttribute("warpgut:schema").Set(1)
    stage.GetRootLayer().Save()
    old = read_scene(tmp_path / "old.usda")
    assert old.motility == typed.motility and old.motility_table() == scene.motility_table()
    st.CreateAttribute("warpgut:motility:birthPeriod", Sdf.ValueTypeNames.Double).Set(15.0)
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match="both as warpgut:motility"):
        read_scene(tmp_path / "old.usda")


def test_a_typed_motility_attribute_changes_the_table_and_a_partial_row_set_is_refused(tmp_path):
    from pxr import Usd

    path = write_scene(paper_scene("ep_ys100", dx=4e-3, end_time=0.1), tmp_path / "s.usda")
    stage = Usd.Stage.Open(path)
    st = stage.GetPrimAtPath("/World/Stomach")
    st.GetAttribute("warpgut:motility:birthPeriod").Set(15.0)
    st.GetAttribute("warpgut:sphincter:openDiameter").Set(0.008)
    stage.GetRootLayer().Save()
    table = read_scene(path).motility_table()
    assert table.birth_period == 15.0 and table.sphincter_open_diameter == 0.008
    st.RemoveProperty("warpgut:motility:width")
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match="rows need exactly the columns"):
        read_scene(path).motility_table()
    del st, stage  # let go of the layer, so that read_scene reads the file as edited below
    good = Path(path).read_text()
    for line, edit, words in (("double[] warpgut:motility:speed = [", "double warpgut:motility:speed = 0.003",
                               "warpgut:motility:speed must be an array of numbers"),
                              ("double warpgut:motility:birthPeriod = ", 'string warpgut:motility:birthPeriod = "soon"',
                               "warpgut:motility:birthPeriod must be a number")):
        lines = good.splitlines()
        k = next(i for i, ln in enumerate(lines) if ln.strip().startswith(line))
        lines[k] = "        " + edit  # a hand edit of the text with the wrong type
        Path(path).write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=words):
            read_scene(path)


def test_output_stage_run_clock_and_colour_field_are_declared(tmp_path):
    from pxr import Usd

    path = str(tmp_path / "run.usdc")
    u = RunUSD(path, time_codes_per_second=20, wall_faces=np.array([[0, 1, 2]]), bead_names=["b"],
               bead_fields={"b": "damage"})
    u.add_frame(0.0, wall_points=np.eye(3) * 0.01, beads={"b": {"points": np.zeros((1, 3)), "damage": np.zeros(1),
                "plastic_strain": np.zeros(1), "fragment": np.zeros(1, np.int32), "centroid": np.zeros(3)}},
                point_width=1e-3, frame_time=0.0)
    u.close()
    stage = Usd.Stage.Open(path)
    declared = {n: (api, t) for api, attrs in schema.declared().items() for n, t in attrs.items()}
    attrs = list(_warpgut_attrs(stage))
    assert {a.GetName() for _, a in attrs} == {"warpgut:time", "warpgut:colourField"}
    for prim, a in attrs:
        api, typ = declared[a.GetName()]
        assert prim.HasAPI(api) and not a.IsCustom() and str(a.GetTypeName()) == typ
