from __future__ import annotations

import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest

import focalnav.experiments
from focalnav.core.errors import FocalnavError
from focalnav.experiments import registry
from focalnav.experiments.registry import Experiment, Metric, Trial


def test_register_get_and_sorted_listing(register_fake: Callable[..., Experiment]) -> None:
    b = register_fake("zz-fake-v1")
    a = register_fake("aa-fake-v2")
    assert registry.get("zz-fake-v1") is b
    ids = [e.id for e in registry.all_experiments()]
    assert ids == sorted(ids)
    assert ids.index(a.id) < ids.index(b.id)


def test_duplicate_id_is_refused(register_fake: Callable[..., Experiment],
                                 fake_factory: Callable[..., Experiment]) -> None:
    register_fake("dup-fake-v1")
    with pytest.raises(FocalnavError, match="dup-fake-v1 is already registered"):
        registry.register(fake_factory("dup-fake-v1"))


@pytest.mark.parametrize("bad_id", ["fake", "fake-v", "Fake-v1", "fake_v1", "fake-v1-", "-v1",
                                    "fake--x-v1", "fake-v1.0"])
def test_unversioned_id_is_refused(fake_factory: Callable[..., Experiment], bad_id: str) -> None:
    with pytest.raises(FocalnavError, match="versioned"):
        registry.register(fake_factory(bad_id))


def test_unknown_id_lists_known(register_fake: Callable[..., Experiment]) -> None:
    register_fake("known-fake-v1")
    with pytest.raises(FocalnavError, match=r"unknown experiment 'nope-v1' \(known: .*known-fake-v1"):
        registry.get("nope-v1")


def test_unregister_removes(fake_factory: Callable[..., Experiment]) -> None:
    registry.register(fake_factory("gone-fake-v1"))
    registry.unregister("gone-fake-v1")
    registry.unregister("gone-fake-v1")  # unknown ids are ignored
    with pytest.raises(FocalnavError):
        registry.get("gone-fake-v1")


def test_register_checks_fields(fake_factory: Callable[..., Experiment]) -> None:
    import dataclasses

    good = fake_factory("fields-fake-v1")
    for change, match in [({"title": ""}, "title"), ({"departures": ["x"]}, "departures"),
                          ({"run_trial": 3}, "callables"), ({"figures": "x"}, "figures")]:
        with pytest.raises(FocalnavError, match=match):
            registry.register(dataclasses.replace(good, **change))
    with pytest.raises(TypeError):
        registry.register("not an experiment")  # type: ignore[arg-type]


def test_experiment_modules_are_imported_on_first_use(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "fn_test_exp_mod.py").write_text(textwrap.dedent("""
        from focalnav.experiments.registry import Experiment, Metric, Trial, register
        register(Experiment(id="module-fake-v1", title="t", summary="s", paper=None,
                            trials=lambda p: [Trial("a", {}, 0)],
                            run_trial=lambda t: [Metric("m", 1.0)]))
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(focalnav.experiments, "EXPERIMENT_MODULES", ("fn_test_exp_mod",))
    monkeypatch.setattr(registry, "_LOADED_MODULES", set())
    try:
        assert registry.get("module-fake-v1").title == "t"
        assert "module-fake-v1" in [e.id for e in registry.all_experiments()]  # not re-imported
    finally:
        registry.unregister("module-fake-v1")
        sys.modules.pop("fn_test_exp_mod", None)


def test_check_trials(fake_factory: Callable[..., Experiment]) -> None:
    exp = fake_factory()
    assert len(registry.check_trials(exp, exp.trials("quick"))) == 3
    with pytest.raises(FocalnavError, match="duplicate trial key 'a'"):
        registry.check_trials(exp, [Trial("a", {}, 0), Trial("a", {}, 1)])
    with pytest.raises(FocalnavError, match="JSON"):
        registry.check_trials(exp, [Trial("a", {"x": object()}, 0)])
    with pytest.raises(FocalnavError, match="seed"):
        registry.check_trials(exp, [Trial("a", {}, -1)])
    with pytest.raises(FocalnavError, match="Trial objects"):
        registry.check_trials(exp, ["a"])  # type: ignore[list-item]


def test_check_metrics(fake_factory: Callable[..., Experiment]) -> None:
    exp = fake_factory()
    trial = Trial("a", {}, 0)
    out = registry.check_metrics(exp, trial, [Metric("m", 3, paper=2)])
    assert out == (Metric("m", 3.0, "", 2.0, ""),) and isinstance(out[0].value, float)
    with pytest.raises(FocalnavError, match="duplicate metric 'm'"):
        registry.check_metrics(exp, trial, [Metric("m", 1.0), Metric("m", 2.0)])
    with pytest.raises(FocalnavError, match="not a number"):
        registry.check_metrics(exp, trial, [Metric("m", "x")])  # type: ignore[arg-type]
    with pytest.raises(FocalnavError, match="infinite"):
        registry.check_metrics(exp, trial, [Metric("m", float("inf"))])
    with pytest.raises(FocalnavError, match="Metric objects"):
        registry.check_metrics(exp, trial, [("m", 1.0)])  # type: ignore[list-item]
