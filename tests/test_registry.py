import pytest

from vsbench.errors import PluginError, UnknownNameError, UsageError
from vsbench.methods import Method
from vsbench.models.backbone import Backbone
from vsbench.models.fusion import Fusion
from vsbench.registry import EncoderView, Registry, check_kind


def build(self, *args, **kwargs):
    raise AssertionError("not built in these tests")


def fit(self, data, out, **settings):
    raise AssertionError("not fitted in these tests")


def policy(self, artifact, **options):
    raise AssertionError("no policy in these tests")


# What each base class requires of a subclass (``required``), for classes made on the fly.
COMPLETE = {
    Backbone: {"stem_channels": 4, "feature_channels": 8, "build": build},
    Fusion: {"build": build},
    Method: {"fit": fit, "policy": policy},
}


class Alpha(Backbone):
    """First line of the docstring.

    More detail.
    """

    stem_channels, feature_channels, build = 4, 8, build


class Mid(Fusion):
    """A fusion."""

    build = build


def make(kind, base, *names):
    registry = Registry(kind, base)
    for name in names:
        registry.register(name, type(name, (base,), dict(COMPLETE[base])), plugin="p")
    return registry


def test_get_returns_entry_with_description_and_plugin():
    registry = Registry("backbone", Backbone)
    registry.register("alpha", Alpha, plugin="first")
    entry = registry.get("alpha")
    assert (entry.kind, entry.name, entry.obj, entry.plugin) == (
        "backbone",
        "alpha",
        Alpha,
        "first",
    )
    assert entry.description == "First line of the docstring."


def test_unknown_name_suggests_closest_and_the_listing_command():
    registry = make("backbone", Backbone, "resnet18", "resnet50", "vgg16")
    with pytest.raises(UnknownNameError) as error:
        registry.get("resnt18")
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith("unknown backbone 'resnt18'; did you mean resnet18")
    assert "vsbench plugins list --kind backbone" in message


def test_unknown_name_without_close_names_still_says_where_to_look():
    registry = make("scene", Backbone, "tabletop")
    with pytest.raises(UnknownNameError, match=r"^unknown scene 'zzz' \(list them with"):
        registry.get("zzz")


def test_wildcards_filter_sorted_names():
    registry = make("backbone", Backbone, "vgg16", "resnet18", "resnet50")
    assert registry.names() == ["resnet18", "resnet50", "vgg16"]
    assert registry.names("resnet*") == ["resnet18", "resnet50"]
    assert registry.names("*16") == ["vgg16"]
    assert registry.names("nothing*") == []


def test_duplicate_is_rejected_naming_both_plugins():
    registry = Registry("backbone", Backbone)
    registry.register("alpha", Alpha, plugin="first")
    with pytest.raises(PluginError, match=r"by plugin 'first' and by plugin 'second'"):
        registry.register("alpha", Alpha, plugin="second")


@pytest.mark.parametrize("obj", [Alpha(), Mid, "alpha", None])
def test_type_is_checked(obj):
    with pytest.raises(PluginError, match=r"expected a subclass of"):
        Registry("backbone", Backbone).register("alpha", obj, plugin="p")


def test_encoders_are_every_fusion_with_every_backbone():
    view = EncoderView(
        make("fusion", Fusion, "single", "ours"), make("backbone", Backbone, "vgg16", "res_net")
    )
    assert view.names() == ["ours_res_net", "ours_vgg16", "single_res_net", "single_vgg16"]
    assert view.names("ours_*") == ["ours_res_net", "ours_vgg16"]
    entry = view.get("ours_res_net")
    assert (entry.fusion.name, entry.backbone.name) == ("ours", "res_net")
    assert "ours_vgg16" in view and "ours_vgg" not in view


def test_encoder_names_resolve_with_underscores_in_both_parts():
    view = EncoderView(
        make("fusion", Fusion, "late", "late_mid"), make("backbone", Backbone, "mid_net", "net")
    )
    assert view.get("late_mid_net").fusion.name in {"late", "late_mid"}
    entry = view.get("late_mid_net")
    assert f"{entry.fusion.name}_{entry.backbone.name}" == "late_mid_net"


def test_unknown_encoder_suggests_closest():
    view = EncoderView(make("fusion", Fusion, "ours"), make("backbone", Backbone, "resnet18"))
    with pytest.raises(UnknownNameError, match=r"did you mean ours_resnet18\?"):
        view.get("ours_resnet19")


def test_check_kind_accepts_known_and_suggests_singular():
    kinds = ["backbone", "encoder", "scene"]
    assert check_kind("scene", kinds) == "scene"
    with pytest.raises(UsageError, match=r"unknown kind 'scenes'; did you mean scene\?"):
        check_kind("scenes", kinds)


class Named(Method):
    """A method that states its name."""

    name = "named"
    fit, policy = fit, policy


class Renamed(Named):
    """A variant that forgot to set its own name."""


class Nameless(Method):
    """A method that sets no name at all."""

    fit, policy = fit, policy


def test_a_method_registers_under_its_own_name():
    registry = Registry("method", Method)
    registry.register("named", Named, plugin="p")
    assert registry.get("named").obj is Named


@pytest.mark.parametrize(
    ("cls", "inherited", "owner"),
    [(Renamed, "'named'", f"{__name__}.Named"), (Nameless, "''", "vsbench.methods.Method")],
)
def test_a_method_whose_name_is_not_its_registered_one_is_refused(cls, inherited, owner):
    with pytest.raises(PluginError) as error:
        Registry("method", Method).register("variant", cls, plugin="p")
    assert str(error.value) == (
        f"plugin 'p' registered method 'variant' as {cls.__qualname__}, whose name is "
        f"{inherited} (set in {owner}); add name = 'variant' to class {cls.__qualname__}"
    )


def test_kinds_without_a_name_attribute_are_not_name_checked():
    registry = Registry("backbone", Backbone)
    registry.register("anything", Alpha, plugin="p")
    assert not hasattr(Alpha, "name")


class NoPolicy(Method):
    """A method that trains but cannot servo."""

    name = "no_policy"
    fit = fit


class NoWidth(Backbone):
    """A backbone that forgot its feature width."""

    stem_channels, build = 4, build


@pytest.mark.parametrize(
    ("kind", "base", "cls", "missing", "required"),
    [
        ("method", Method, NoPolicy, "policy", "fit and policy"),
        (
            "backbone",
            Backbone,
            NoWidth,
            "feature_channels",
            "stem_channels and feature_channels",
        ),
    ],
)
def test_a_class_that_leaves_out_what_its_kind_requires_is_refused_in_one_line(
    kind, base, cls, missing, required
):
    import inspect

    name = cls.name if kind == "method" else "no_width"
    with pytest.raises(PluginError) as error:
        Registry(kind, base).register(name, cls, plugin="mnv3")
    line = inspect.getsourcelines(cls)[1]
    assert str(error.value) == (
        f"plugin 'mnv3' registered {kind} '{name}' as {cls.__qualname__} ({__file__}:{line}), "
        f"which does not define {missing}: a {base.__qualname__} must define {required} "
        "(skip the plugin with VSBENCH_DISABLE_PLUGINS=mnv3)"
    )


def test_a_method_that_inherits_fit_from_a_complete_method_is_accepted():
    class Variant(Named):
        name = "variant"

    registry = Registry("method", Method)
    registry.register("variant", Variant, plugin="p")
    assert registry.get("variant").obj is Variant
