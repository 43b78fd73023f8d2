import sys
import textwrap

import numpy as np
import pytest

from h2g_bench import registry
from h2g_bench.registry import UnknownMethodError, available_methods, get_method_class, make_method


def test_builtin_methods_are_found():
    assert "oracle" in available_methods()
    assert get_method_class("oracle").name == "oracle"


def test_each_builtin_module_registers_exactly_the_names_the_lazy_table_gives_it():
    """``registry.BUILTIN_METHODS`` lets a name be resolved by importing its module alone; the table must
    say what the modules register. Checked in a fresh process, each module imported alone."""
    import json
    import subprocess

    code = textwrap.dedent("""
        import importlib, json
        from h2g_bench import registry
        out = {}
        for mod in registry.BUILTIN_MODULES:
            before = set(registry._REGISTRY)
            importlib.import_module(mod)
            out.update({name: mod for name in set(registry._REGISTRY) - before})
        print(json.dumps(out))
    """)
    found = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    assert found == registry.BUILTIN_METHODS


def test_resolving_a_method_without_networks_imports_no_torch():
    """`h2g-bench run --method oracle` (and every worker of it) resolves the name without importing the
    learned methods' modules, so torch is never loaded; a learned method still resolves as before."""
    import subprocess

    code = textwrap.dedent("""
        import sys
        from h2g_bench.registry import get_method_class, make_method
        for name in ("oracle", "noop", "retarget", "computed", "mimicfunc", "oracle-tracker"):
            make_method(name)
        assert "torch" not in sys.modules, [m for m in sys.modules if m.startswith("h2g_bench.methods")]
        assert get_method_class("cosmoh2g-quat").name == "cosmoh2g-quat" and "torch" in sys.modules
    """)
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_whole_run_of_a_method_without_networks_never_loads_torch(smoke_root, tmp_path):
    """`h2g-bench run --method noop`, the command line's parsing, the run file and the episode itself
    (``--executor inline``: in this process), on the smoke suite."""
    import subprocess

    code = textwrap.dedent(f"""
        import sys
        from h2g_bench.cli import main
        rc = main(["run", "--method", "noop", "--dataset", {str(smoke_root)!r}, "--limit", "1", "--executor",
                   "inline", "--out", {str(tmp_path)!r}, "--quiet"])
        assert rc in (0, None), rc
        assert "torch" not in sys.modules, sorted(m for m in sys.modules if m.split(".")[0] == "torch")[:3]
    """)
    subprocess.run([sys.executable, "-c", code], check=True)
    assert list(tmp_path.rglob("*.jsonl"))


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(UnknownMethodError, match="oracle"):
        get_method_class("definitely-not-a-method")


def test_entry_point_plugin_from_a_third_party_distribution(tmp_path, monkeypatch):
    """A real (installed-on-sys.path) distribution with an h2g_bench.methods entry point."""
    pkg = tmp_path / "my_h2g_plugin"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent('''
        import numpy as np
        from h2g_bench.plan import GripperPlan
        from h2g_bench.registry import BaseMethod

        class StayPut(BaseMethod):
            """Plans one pose above the object (a plug-in for the test)."""
            def plan(self, demo, *, rng):
                T = np.array(demo.object_pose_start, dtype=float)
                return GripperPlan(poses=T[None], timestamps=np.zeros(1))
    '''))
    dist = tmp_path / "my_h2g_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-h2g-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[h2g_bench.methods]\nstay-put = my_h2g_plugin:StayPut\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_DISCOVERED", False)
    try:
        assert "stay-put" in registry.discover(force=True)
        m = make_method("stay-put")
        assert type(m).__name__ == "StayPut"
    finally:
        registry._REGISTRY.pop("stay-put", None)
        sys.modules.pop("my_h2g_plugin", None)


def test_duplicate_registration_is_refused():
    @registry.register_method("tmp-unique-name")
    class A(registry.BaseMethod):
        pass

    try:
        with pytest.raises(ValueError, match="already registered"):
            @registry.register_method("tmp-unique-name")
            class B(registry.BaseMethod):
                pass
    finally:
        registry._REGISTRY.pop("tmp-unique-name", None)


def test_oracle_refuses_a_demo(smoke):
    ep_id = smoke.episode_ids("test")[0]
    oracle = make_method("oracle")
    with pytest.raises(TypeError):
        oracle.plan(smoke.demo(ep_id), rng=np.random.default_rng(0))
    plan = oracle.plan(smoke.load(ep_id), rng=np.random.default_rng(0)).validate()
    assert plan.poses.shape[1:] == (4, 4) and plan.closed.all()
