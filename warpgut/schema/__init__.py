"""The ``warpgut:`` attributes as a codeless USD schema (plugInfo.json + generatedSchema.usda beside this file),
registered with pxr's plugin registry by ``register()`` before warpgut reads or writes a stage.

Applied API schemas: ``WarpgutSceneAPI`` (/World: run settings), ``WarpgutStomachAPI`` (the stomach mesh:
centreline, pylorus, procedural arguments, the motility table as typed attributes), ``WarpgutDigestaAPI``
(/World/Digesta), ``WarpgutSolidMaterialAPI`` (a bead material's solid law), ``WarpgutRunAPI`` (/Run of an output
stage) and ``WarpgutColourFieldAPI`` (a bead's points in an output stage). No attribute has a fallback value: an
unauthored one reads as None, and the defaults stay those of warpgut.stomach.scene.MealScene and the materials.

A viewer (usdview, Omniverse) finds the schema through ``PXR_PLUGINPATH_NAME=<PATH>``, PATH being this folder
(``python -c "import warpgut.schema as s; print(s.PATH)"``); without it the attributes show as custom ones."""

import json
import os

PATH = os.path.dirname(os.path.abspath(__file__))
"""Folder of plugInfo.json and generatedSchema.usda."""

_registered = False


def register() -> None:
    """Register the warpgut schema plugin with pxr (once a process; later calls do nothing)."""
    global _registered
    if _registered:
        return
    from pxr import Plug

    Plug.Registry().RegisterPlugins(PATH)
    _registered = True


def declared() -> dict:
    """{applied API schema name: {attribute name: USD type name}} of every API schema plugInfo.json lists, as the
    registered schema declares them."""
    from pxr import Usd

    register()
    with open(os.path.join(PATH, "plugInfo.json"), encoding="utf-8") as f:
        types = json.load(f)["Plugins"][0]["Info"]["Types"]
    out = {}
    for api in (t["alias"]["UsdSchemaBase"] for t in types.values()):
        d = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(api)
        out[api] = {} if d is None else {n: str(d.GetAttributeDefinition(n).GetTypeName())
                                         for n in d.GetPropertyNames()}
    return out
