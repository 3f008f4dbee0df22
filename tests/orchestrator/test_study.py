"""Study loading and validation: every bad setting is rejected before a run, naming the setting."""

import tomllib

import pytest

from orchestrator.cli.main import main
from orchestrator.config.study import dump_toml, load_study
from orchestrator.errors import StudyError


def _run_cli(tmp_path, capsys, *args, config_text=None):
    argv = ["run", "--out", str(tmp_path / "r.h5")]
    if config_text is not None:
        cfg = tmp_path / "study.toml"
        cfg.write_text(config_text)
        argv += ["--config", str(cfg)]
    code = main(argv + list(args))
    return code, capsys.readouterr().err


@pytest.mark.parametrize("args, config, setting", [
    (["--speed", "-5"], None, "train.speed_kmh must be in (0.0, 600.0], got -5.0"),
    (["--speed", "700"], None, "train.speed_kmh must be in (0.0, 600.0]"),
    (["--dt", "0"], None, "run.dt must be in (0.0, 0.1]"),
    (["--coupling", "newton"], None, "coupling.name must be one of"),
    ([], "[train]\nspeed_kmh = 240.0\ncolor = 'red'\n", "train.color is not a known setting"),
    ([], "[trak]\nirregularity = 'none'\n", "trak is not a known setting"),
    ([], "[track]\nwavelength_min = 50.0\nwavelength_max = 40.0\n",
     "track.wavelength_max must exceed track.wavelength_min"),
    ([], "[track]\nn_components = 0\n", "track.n_components must be in [1, 100000]"),
    ([], "[track]\nn_components = 2.5\n", "track.n_components must be an integer"),
    ([], "[track]\npartition = 'random'\n", "track.partition must be one of"),
    ([], "[track]\nmodulation_c = -0.7\n", "track.modulation_c must be in (0.0, 10.0]"),
    ([], "[bridge]\nn_spans = 0\n", "bridge.n_spans must be an integer >= 1"),  # BridgeParams
    ([], "[bridge]\nn_spans = 51\n", "bridge.n_spans must be at most 50"),  # the study's bound
    ([], "[bridge]\ndamping_ratio = 1.5\n", "bridge.damping_ratio must be in [0, 1)"),
    ([], "[bridge]\nEI_y = 'stiff'\n", "bridge.EI_y must be a number"),
    ([], "[coupling]\nmax_iterations = 1\n", "coupling.max_iterations must be in [2, 1000]"),
    ([], "[train]\ncars = ['tractor', 'locomotive']\n", "train.cars car 2 has type 'locomotive'"),
    ([], "[train.overrides.9]\nm_c = 1.0\n", "train.overrides.9 must be a car number in [1, 8]"),
    ([], "[train.overrides.2]\nwheels = 4\n", "train.overrides.2.wheels is not a vehicle parameter"),
    ([], "[train.overrides.2]\nk1z = -3.0\n", "train.overrides.2.k1z must be positive"),
    ([], "[car_types.heavy]\nm_c = 5e4\n", "car_types.heavy.base must name the car type"),
    ([], "[output]\nchannels = ['car9.body.az']\n", "output.channels pattern 'car9.body.az'"),
    ([], "[engine]\nname = 'quantum'\n", "engine.name must be one of"),
    ([], "[run\n", "--config is not valid TOML"),
])
def test_bad_setting_exits_2_naming_it(tmp_path, capsys, args, config, setting):
    code, err = _run_cli(tmp_path, capsys, *args, config_text=config)
    assert code == 2
    assert setting in err
    assert not (tmp_path / "r.h5").exists()


def test_missing_config_file_exits_2(tmp_path, capsys):
    code = main(["run", "--config", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "r.h5")])
    assert code == 2
    assert "--config cannot be read" in capsys.readouterr().err


def test_bad_choice_flag_exits_2(tmp_path, capsys):
    code = main(["run", "--irregularity", "bumpy", "--out", str(tmp_path / "r.h5")])
    assert code == 2
    assert "--irregularity" in capsys.readouterr().err


def test_out_must_be_hdf5(tmp_path, capsys):
    code = main(["run", "--out", str(tmp_path / "r.csv")])
    assert code == 2
    assert "--out must be an HDF5 file" in capsys.readouterr().err


def test_default_is_the_papers_case():
    s = load_study()
    assert s.train.car_types == ("tractor",) + ("trailer",) * 6 + ("tractor",)
    assert s.train.speed_kmh == 240.0
    assert s.train.cars[0]["m_c"] == 48000.0 and s.train.cars[1]["m_c"] == 44000.0  # Table 2
    assert s.train.cars[0]["k1z"] == 1.04e6  # Table 2 "kN/m" read as N/m (docs/model.md)
    assert s.bridge.length == 96.0
    assert s.track.irregularity == "vertical"
    assert s.coupling.name == "gauss-seidel"


def test_overrides_and_custom_car_type(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text("[car_types.heavy]\nbase = 'trailer'\nm_c = 52000.0\n"
                   "[train]\ncars = ['tractor', 'heavy']\n[train.overrides.1]\nc2z = 7e4\n")
    s = load_study(cfg, {"train.speed_kmh": 300.0, "track.seed": None})
    assert s.train.speed_m_s == pytest.approx(300 / 3.6)
    assert s.train.cars[1]["m_c"] == 52000.0 and s.train.cars[1]["k1z"] == 7.0e5
    assert s.train.cars[0]["c2z"] == 7e4 and s.train.cars[0]["k1z"] == 1.04e6


def test_time_step_reduced_to_resolve_the_band():
    # 420 km/h, lambda_min = 2 m: period 2 / 116.67 = 17.14 ms, 20 steps -> h <= 0.857 ms, so the
    # requested 1 ms is divided by ceil(1 / 0.857) = 2.
    s = load_study(overrides={"train.speed_kmh": 420.0})
    assert s.run.dt == 0.0005 and s.run.dt_requested == 0.001
    smooth = load_study(overrides={"train.speed_kmh": 420.0, "track.irregularity": "none"})
    assert smooth.run.dt == 0.001  # no band to resolve on a smooth rail
    assert load_study().run.dt == 0.001  # 240 km/h: 1.5 ms allowed


def test_toml_text_round_trips():
    s = load_study(overrides={"train.speed_kmh": 123.5})
    again = tomllib.loads(s.toml_text)
    assert again == dict(s.data)
    assert again["train"]["speed_kmh"] == 123.5


def test_study_error_carries_setting():
    with pytest.raises(StudyError) as info:
        load_study(overrides={"run.tail": -1.0})
    assert info.value.setting == "run.tail"


def test_dump_toml_quotes_numeric_keys():
    text = dump_toml({"train": {"overrides": {"3": {"m_c": 1.0}}}})
    assert tomllib.loads(text) == {"train": {"overrides": {"3": {"m_c": 1.0}}}}
