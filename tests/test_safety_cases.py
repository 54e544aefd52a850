"""Issue 31's case list: every numbered case of the issue and the tests that hold it (the
command, the exit code, what is left on disk). The map is checked against the test files:
a case whose tests were removed or renamed fails here. Case 16's closed sphere runs here."""
from __future__ import annotations

import ast

import pytest

from conftest import ROOT
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

CASES = {
    1: ["test_job_safety.py::test_a_users_folder_beside_the_output_is_never_removed_or_renamed",
        "test_job_safety.py::test_what_a_killed_run_left_is_cleaned_as_its_journal_says"],
    2: ["test_job_safety.py::test_a_lock_that_is_a_symbolic_link_is_refused_and_its_target_untouched"],
    3: ["test_panels_set.py::test_a_failed_run_leaves_the_previous_set_untouched"],
    4: ["test_safety_outputs.py::test_lpc_full_disk_leaves_the_old_set", "test_safety_outputs.py::test_lpc_full_disk_creates_nothing",
        "test_safety_outputs.py::test_topology_full_disk_leaves_the_old_mesh",
        "test_safety_outputs.py::test_subdivide_full_disk_leaves_the_old_mesh",
        "test_safety_outputs.py::test_planarize_full_disk_leaves_the_old_set",
        "test_safety_outputs.py::test_planarize_writes_the_whole_set"],
    5: ["test_safety_outputs.py::test_topology_says_the_levels_it_laid_and_subdivide_warns"],
    6: ["test_safety_params.py::test_tolerance_and_measure_disagree", "test_safety_params.py::test_tolerance_with_its_own_measure"],
    7: ["test_panels_set.py::test_two_flags_naming_one_file_are_refused_before_any_work",
        "test_safety_outputs.py::test_two_flags_naming_one_file_are_refused_before_any_work"],
    8: ["test_safety_params.py::test_topology_with_an_explicit_layout_refused"],
    9: ["test_safety_params.py::test_relative_tolerance_above_20_percent",
        "test_safety_params.py::test_absolute_tolerance_above_a_fifth_of_the_mean_edge",
        "test_safety_outputs.py::test_panels_refuses_a_mesh_off_the_surface",
        "test_safety_params.py::test_topology_panel_size_above_the_surface",
        "test_safety_inputs.py::test_a_topology_mesh_off_the_surface_is_refused_before_work"],
    10: ["test_safety_inputs.py::test_a_step_with_a_block_lost_in_the_middle_is_refused"],
    11: ["test_site_coordinates.py::test_moved_and_scaled_roofs_give_the_same_panels"],
    12: ["test_safety_inputs.py::test_a_signal_in_the_first_seconds_exits_130_or_143_leaving_nothing",
         "test_safety_inputs.py::test_a_signal_after_the_outputs_landed_keeps_the_exit_status"],
    13: ["test_safety_params.py::test_panelize_panel_size_1e_300", "test_safety_params.py::test_thickness_beyond_1e6_m",
         "test_safety_params.py::test_levels_beyond_12", "test_safety_params.py::test_vertex_at_1e300_with_surface",
         "test_safety_inputs.py::test_a_file_name_the_system_refuses_is_bad_input"],
    14: ["test_safety_params.py::test_lpc_work_guards", "test_safety_params.py::test_subdivide_smooth_above_1000"],
    15: ["test_fabricate_inputs.py::test_panels_names_the_dxf_it_was_given_when_a_part_does_not_fit",
         "test_fabricate_inputs.py::test_panelize_refuses_a_sheet_smaller_than_the_panel_before_any_work",
         "test_safety_inputs.py::test_an_output_folder_that_is_a_mount_point_is_refused_before_work"],
    16: ["test_safety_inputs.py::test_an_iges_ending_in_a_dos_end_of_file_byte_reads",
         "test_safety_cases.py::test_a_closed_sphere_is_panelled"],
}


def _tests_in(name: str) -> set:
    tree = ast.parse((ROOT / "tests" / name).read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_case_has_its_tests(case):
    for ref in CASES[case]:
        file, name = ref.split("::")
        assert name in _tests_in(file), f"case {case}: {ref} is gone"


def test_the_list_is_the_issues_sixteen_cases():
    assert sorted(CASES) == list(range(1, 17))


def test_a_closed_sphere_is_panelled(tmp_path):
    """Case 16: a whole sphere (a periodic face, umbilic everywhere) got "mesh has no faces";
    it is panelled as the grid with its pole fans."""
    from pqcad.cad import make
    from pqcad.cad.io import write_step

    path = tmp_path / "sphere.step"
    write_step(path, make.face_from_geom(make.sphere(10.0)), "m")
    r = pqcad_run("panelize", str(path), "-o", str(tmp_path / "o"),
                        "--panel-size", "3m", "-q")
    assert r.returncode == 0, r.stderr
    assert "no faces" not in r.stderr
