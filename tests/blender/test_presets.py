"""Quality presets in the add-on: ``scene.whitted.preset`` applies raycast_core.presets' draft /
final / reference settings, reads back which preset is active, and shows the measured costs."""
import dataclasses

import pytest

pytestmark = pytest.mark.blender


@pytest.mark.parametrize("name", ["draft", "final", "reference"])
def test_applying_a_preset_gives_its_render_settings(name, open_blend, bpy_module):
    from raycast_core.presets import PRESETS, preset
    from addon.export import render_settings_from_scene
    sc = open_blend("whitted", 20)
    p = sc.whitted
    p.samples, p.max_depth, p.offset, p.shadows = 3, 1, "ulp", "OFF"       # anything else first
    p.threads, p.tile_size = 3, 32
    p.preset = name
    assert p.preset == name
    got = render_settings_from_scene(sc)
    # the preset sets the quality settings; the machine's (threads, tile size, backend) and
    # Blender's own (film, filter size) stay the scene's
    want = preset(name).with_(threads=3, tile_size=32, backend="reference",
                              transparent_film=bool(sc.render.film_transparent),
                              filter_width=got.filter_width)
    # fixed_epsilon is a FloatProperty: stored as float32, so equal to float32 precision
    assert got.fixed_epsilon == pytest.approx(want.fixed_epsilon, rel=1e-6)
    assert dataclasses.replace(got, fixed_epsilon=want.fixed_epsilon) == want
    assert p.samples == PRESETS[name].settings.samples
    # any change by hand makes it Custom; Custom itself changes nothing
    p.samples += 1
    assert p.preset == "CUSTOM"
    before = render_settings_from_scene(sc)
    p.preset = "CUSTOM"
    assert render_settings_from_scene(sc) == before


class _Layout:
    """Records what a panel's draw() puts in it."""
    use_property_split = False

    def __init__(self):
        self.props, self.labels = [], []

    def column(self, **kw):
        return self

    row = column

    def prop(self, data, name, **kw):
        self.props.append(name)

    def label(self, text="", **kw):
        self.labels.append(text)


def test_preset_tooltips_and_panel_show_the_measured_cost(open_blend, bpy_module):
    from raycast_core.presets import PRESETS
    from addon import properties, ui
    sc = open_blend("whitted", 20)
    items = {i.identifier: i for i in sc.whitted.bl_rna.properties["preset"].enum_items}
    assert set(items) == {"CUSTOM"} | set(PRESETS)
    for name, pr in PRESETS.items():
        cost = properties.preset_cost(name)
        assert f"{pr.measured_ms:,.1f} ms" in cost and f"{pr.measured_rmse:.2g}" in cost
        assert cost in items[name].description and pr.description in items[name].description
        sc.whitted.preset = name
        panel = type("P", (), {"layout": _Layout()})()
        ui.RENDER_PT_whitted_sampling.draw(panel, type("C", (), {"scene": sc})())
        assert panel.layout.props[0] == "preset"
        assert panel.layout.labels == [f"Measured: {cost}"]


def test_rendering_space_property_reaches_the_settings(open_blend, bpy_module):
    """The Rendering Space enum (Auto by default) is passed through; presets leave it alone."""
    from addon.export import render_settings_from_scene
    sc = open_blend("whitted", 20)
    p = sc.whitted
    assert p.render_space == "auto" and render_settings_from_scene(sc).render_space == "auto"
    p.render_space = "world"
    assert render_settings_from_scene(sc).render_space == "world"
    p.preset = "final"
    assert render_settings_from_scene(sc).render_space == "world"
