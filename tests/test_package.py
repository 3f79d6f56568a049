"""The package contract: light import, one CLI under two names, documented public names."""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import photokit

MODULES = ["rotation", "camera", "collinearity", "errors", "lsq", "dlt", "resection", "twoview", "triangulation",
           "similarity", "grading"]


def test_import_does_not_pay_for_sympy_or_matplotlib():
    code = ("import sys, photokit; heavy = [m for m in ('sympy', 'matplotlib', 'scipy.linalg', 'scipy.spatial', "
            "'scipy.stats') "
            "if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"import photokit imported {out}"


def test_lazy_subpackages():
    assert photokit.symbolic.opk_matrix is not None
    assert "symbolic" in dir(photokit)
    with pytest.raises(AttributeError):
        photokit.no_such_thing  # noqa: B018


@pytest.mark.parametrize("name", MODULES)
def test_public_names_documented(name):
    mod = importlib.import_module(f"photokit.{name}")
    assert mod.__doc__ and len(mod.__doc__) > 200
    for public in mod.__all__:
        obj = getattr(mod, public)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__, f"photokit.{name}.{public} has no docstring"


ISSUE_NAMES = {
    "rotation": ["rotation_2d", "active_rotation", "passive_rotation", "rodrigues", "axis_angle", "skew",
                 "opk_to_matrix", "matrix_to_opk", "euler_to_matrix", "matrix_to_euler", "opk_jacobian",
                 "euler_jacobian", "matrix_to_quaternion", "quaternion_to_matrix", "rotvec_to_matrix",
                 "matrix_to_rotvec", "to_scipy", "from_scipy", "apr_to_matrix", "matrix_to_apr"],
    "camera": ["InteriorOrientation", "Distortion", "distort", "undistort", "PixelFrame", "RC10_2061"],
    "dlt": ["dlt", "dlt_parameters", "refine_projection"],
    "twoview": ["fundamental_8pt", "fundamental_7pt", "essential_5pt", "decompose_essential", "relative_pose",
                "relative_orientation", "epipoles", "epipolar_lines", "nearest_essential"],
    "triangulation": ["triangulate_linear", "triangulate_optimal", "triangulate_nview", "space_intersection"],
    "similarity": ["helmert_3d", "similarity_closed_form", "procrustes", "similarity_2d", "affine_2d"],
    "resection": ["p3p_grunert", "resect", "resect_ransac", "select_solution"],
    "lsq": ["adjust_linear", "adjust_nonlinear", "global_test", "data_snooping", "snoop", "adjust_robust",
            "error_ellipse", "confidence_intervals", "similarity_2d", "affine_2d"],
    "collinearity": ["project", "projection_matrix", "decompose_projection", "central_projection",
                     "central_projection_jacobian", "project_jacobians", "direct_georeferencing",
                     "collinearity_residual"],
}


@pytest.mark.parametrize("name", sorted(ISSUE_NAMES))
def test_names_later_issues_build_on(name):
    mod = importlib.import_module(f"photokit.{name}")
    missing = [n for n in ISSUE_NAMES[name] if n not in mod.__all__]
    assert not missing


def test_cli_two_names_same_output():
    a = subprocess.run([sys.executable, "-m", "photokit", "demo"], capture_output=True, text=True, check=True)
    exe = Path(sys.executable).with_name("photokit")  # the console script of this environment
    assert exe.exists(), "the photokit console script is not installed next to this python"
    b = subprocess.run([str(exe), "demo"], capture_output=True, text=True, check=True)
    assert a.stdout == b.stdout
    assert "D vec M (9x3) vs central differences" in a.stdout
    assert "recovered c, xp, yp = 153.167000" in a.stdout


def test_cli_conventions_and_help():
    from photokit.cli import main

    assert main(["conventions"]) == 0
    assert main([]) == 2
    with pytest.raises(SystemExit):
        main(["--version"])


def test_one_version_and_the_distribution_files():
    """The version lives in photokit/__init__.py only: pyproject reads it, CITATION.cff repeats it."""
    import re

    root = Path(__file__).resolve().parent.parent
    pyproject = (root / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and 'attr = "photokit.__version__"' in pyproject
    assert not re.search(r'^version\s*=\s*"', pyproject, re.M), "a second version in pyproject.toml"
    cff = (root / "CITATION.cff").read_text()
    assert re.search(rf"^version:\s*{re.escape(photokit.__version__)}\s*$", cff, re.M), "CITATION.cff's version"
    assert (root / "LICENSE").read_text().startswith("MIT License")
    assert (root / "photokit" / "py.typed").is_file()
