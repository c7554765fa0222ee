"""Generating the Rust module: the same text as codegen's emit, so the
checked-in tfa-generated modules come out byte for byte."""

import pytest

import tfa

REGENERATE = (
    "Regenerate with `UPDATE_GENERATED=1 cargo test -p tfa-tests --test generated_up_to_date`."
)


@pytest.mark.parametrize("module", ["contour_scenario1", "contour_scenario2", "joint_move"])
def test_emit_reproduces_the_checked_in_module(repo, module):
    task = tfa.load_task(repo / "examples" / "tasks" / f"{module}.tfa")
    code = task.emit(source=f"examples/tasks/{module}.tfa", regenerate=REGENERATE)
    assert code == (repo / "generated" / "src" / f"{module}.rs").read_text()


@pytest.mark.parametrize("module", ["contour_scenario1", "contour_scenario2"])
def test_emit_f32_reproduces_the_checked_in_f32_module(repo, module):
    task = tfa.load_task(repo / "examples" / "tasks" / f"{module}.tfa")
    code = task.emit(
        source=f"examples/tasks/{module}.tfa", regenerate=REGENERATE, precision="f32"
    )
    assert code == (repo / "generated" / "src" / f"{module}_f32.rs").read_text()
    assert "f64" not in code
    with pytest.raises(ValueError, match="precision"):
        task.emit(precision="f16")


def test_write_rust_and_options(repo, tmp_path):
    task = tfa.load_task(repo / "examples" / "tasks" / "joint_move.tfa")
    out = tmp_path / "joint_move.rs"
    task.write_rust(out)
    text = out.read_text()
    assert text == task.emit()
    assert "pub struct Controller" in text
    assert "joint_move.tfa" in text.splitlines()[0] + text.splitlines()[1]
    assert "REGULARIZATION: f64 = 1e-5" in text
    assert "REGULARIZATION: f64 = 0.001" in task.emit(regularization=1e-3)
    with pytest.raises(ValueError):
        task.emit(regularization=0.0)
