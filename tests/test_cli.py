import csv
import json
import pytest

from flagenv.cli import _label, main


def test_velocity_json_has_the_documented_keys(capsys):
    rc = main(["velocity", "--A", "0.05", "--L", "1", "--H", "0.125", "--Nm", "8", "--phases", "4",
               "--n-per-wavelength", "32", "--n-per-hair", "2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("U", "U_star", "power", "wall_time_s", "A", "L", "H", "Nm", "mode", "domain", "phases",
                "n_per_wavelength", "n_per_hair", "fidelity"):
        assert key in out
    assert out["U_star"] == pytest.approx(out["U"] / out["U_smooth"])
    assert out["power"] > 0 and out["wall_time_s"] > 0


def test_smooth_velocity_is_negative_and_U_star_one(capsys):
    assert main(["velocity", "--phases", "2", "--n-per-wavelength", "32", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["U"] < 0 and out["U_star"] == 1.0


def test_velocity_reports_the_mesh_it_used(capsys):
    # the flagellum is cut at every hair root: 8 elements per λ with 16 hairs per λ become 17
    assert main(["velocity", "--H", "0.125", "--Nm", "16", "--n-per-wavelength", "8", "--phases", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_per_wavelength"] == 8 and out["n_per_wavelength_used"] == 17
    assert out["n_per_hair_used"] == out["n_per_hair"] == 4 and out["phases_used"] == out["phases"] == 2


def test_surrogate_reports_its_tables_resolution(capsys):
    from flagenv.fidelity.surrogate import load_default

    assert main(["velocity", "--H", "0.125", "--Nm", "16", "--fidelity", "surrogate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    built = load_default().provenance["resolution"]
    assert (out["n_per_hair"], out["phases"]) == (4, 32)  # asked for
    assert out["n_per_hair_used"] == built["n_per_hair"] == 7 and out["phases_used"] == built["phases"] == 16
    assert out["n_per_wavelength_used"] == built["n_per_wavelength"]


def test_sweep_writes_csv_and_plot(tmp_path):
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    rc = main(["sweep", "--vary", "H=0:0.125:3", "--phases", "2", "--n-per-wavelength", "32", "--n-per-hair", "3",
               "--csv", str(out), "--plot", str(png), "--quiet"])
    assert rc == 0
    rows = list(csv.DictReader(open(out)))
    assert [float(r["H"]) for r in rows] == [0.0, 0.0625, 0.125]
    assert float(rows[0]["U"]) < 0 < float(rows[2]["U"])
    assert b"\r" not in out.read_bytes()  # "\n" line endings
    assert png.stat().st_size > 1000
    # the axes carry units
    assert (_label("U"), _label("power"), _label("H")) == ("U [λ/T]", "power [μλ²/T²]", "H* = H/λ")


def test_sweep_csv_has_every_rungs_columns(tmp_path):
    # Fm = 0 is the rigid bem, Fm > 0 the fsi, which adds its own diagnostics: one CSV holds both
    out = tmp_path / "s.csv"
    assert main(["sweep", "--vary", "Fm=0,1", "--A", "0.1", "--H", "0.125", "--Nm", "8", "--n-per-wavelength", "32",
                 "--n-per-hair", "3", "--steps-per-cycle", "16", "--phases", "2", "--csv", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(open(out)))
    assert [r["fidelity"] for r in rows] == ["bem", "fsi"] and rows[0]["converged"] == "" and rows[1]["converged"]


def test_Fm_selects_the_fsi_solver_and_reports_its_diagnostics(capsys):
    rc = main(["velocity", "--A", "0.1", "--H", "0.125", "--Nm", "8", "--Fm", "1", "--n-per-wavelength", "32",
               "--n-per-hair", "3", "--steps-per-cycle", "16", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fidelity"] == "fsi"
    for key in ("Fm", "cycles", "converged", "newton_iterations_max", "steps_per_cycle"):
        assert key in out
    assert out["Fm"] == 1.0 and out["steps_per_cycle"] == 16 and out["converged"] is True
    assert main(["velocity", "--H", "0.125", "--Nm", "8", "--Fm", "0", "--phases", "2", "--n-per-wavelength", "32",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fidelity"] == "bem"  # Fm = 0 means rigid


def test_sweep_records_a_failed_point_and_keeps_the_rest(tmp_path, capsys):
    out = tmp_path / "s.csv"
    rc = main(["sweep", "--vary", "H=0.05,0.3", "--A", "0.2", "--Nm", "32", "--n-per-hair", "16", "--phases", "2",
               "--csv", str(out), "--quiet"])
    assert rc == 0
    rows = list(csv.DictReader(open(out)))
    assert rows[0]["error"] == "" and float(rows[0]["U"]) != 0.0
    assert "NearContactError" in rows[1]["error"] and rows[1]["U"] == ""  # crossing hairs: refused, not faked
    assert "1 of 2 points failed" in capsys.readouterr().err
