"""``[random.parameters]``: distributions, their inverse CDFs, and the range checks before a run.

References: the normal quantile ``Φ⁻¹(0.975) = 1.959963985`` (tables); the lognormal with mean
``m`` and coefficient of variation ``v`` has ``σ_ln² = ln(1 + v²)`` and
``μ_ln = ln m − σ_ln²/2`` (closed form); a normal truncated to ``±k`` standard deviations keeps
its mean and has variance ``σ² (1 − 2 k φ(k) / (2 Φ(k) − 1))`` (closed form, Johnson & Kotz);
the uniform's quantile is ``low + u (high − low)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.config.study import load_study
from orchestrator.errors import StudyError

EXAMPLE = """
[random.parameters]
"train.all.m_c"        = { distribution = "normal",    cov = 0.10, truncate = 4.0 }
"train.cars.3.k2z"     = { distribution = "uniform",   low = 2.4e5, high = 3.6e5 }
"bridge.damping_ratio" = { distribution = "lognormal", mean = 0.01, cov = 0.3, truncate = 4.0 }
"bridge.EI_y"          = { distribution = "normal",    cov = 0.05, truncate = 3.0 }
"""


def _study(tmp_path, text):
    path = tmp_path / "study.toml"
    path.write_text(text)
    return load_study(path)


def test_settings_means_default_to_the_study(tmp_path):
    study = _study(tmp_path, EXAMPLE)
    r = study.random
    assert r.n_dim == 4
    assert r.settings[:8] == tuple(f"train.cars.{i}.m_c" for i in range(1, 9))
    assert r.settings[8:] == ("train.cars.3.k2z", "bridge.damping_ratio", "bridge.EI_y")
    mid = r.values(np.full((1, 4), 0.5))[0]
    # the median of a symmetric (truncated) normal is its mean, the study's value of each car
    assert np.allclose(mid[:8], [c["m_c"] for c in study.train.cars], rtol=1e-12)
    assert mid[10] == pytest.approx(study.bridge.EI_y, rel=1e-12)
    assert mid[8] == pytest.approx(3.0e5, rel=1e-12)


def test_quantiles_against_closed_forms(tmp_path):
    study = _study(tmp_path, """
[random.parameters]
"bridge.EI_y" = { distribution = "normal", std = 1.0e10 }
"bridge.damping_ratio" = { distribution = "lognormal", mean = 0.01, cov = 0.3, truncate = 8.0 }
"train.cars.1.k2z" = { distribution = "uniform", low = 2.4e5, high = 3.6e5 }
""".replace('"bridge.EI_y" = { distribution = "normal", std = 1.0e10 }',
            '"bridge.EI_y" = { distribution = "normal", std = 1.0e10, truncate = 30.0 }'))
    r = study.random
    u = np.array([[0.975, 0.975, 0.25]])
    ei, zeta, k2z = r.values(u)[0]
    assert ei == pytest.approx(377.4e9 + 1.959963985 * 1.0e10, rel=1e-9)
    s2 = math.log1p(0.3 ** 2)
    assert zeta == pytest.approx(math.exp(math.log(0.01) - s2 / 2 + 1.959963985 * math.sqrt(s2)),
                                 rel=1e-8)
    assert k2z == pytest.approx(2.4e5 + 0.25 * 1.2e5, rel=1e-12)
    mean, std = r.entries[1].moments()
    assert mean[0] == pytest.approx(0.01, rel=1e-6) and std[0] == pytest.approx(0.003, rel=1e-6)


def test_truncated_normal_moments(tmp_path):
    study = _study(tmp_path, EXAMPLE)
    mean, std = study.random.entries[3].moments()
    k = 3.0
    phi = math.exp(-k * k / 2) / math.sqrt(2 * math.pi)
    Phi = 0.5 * (1 + math.erf(k / math.sqrt(2)))
    sigma = 0.05 * 377.4e9
    assert mean[0] == pytest.approx(377.4e9, rel=1e-10)
    assert std[0] == pytest.approx(sigma * math.sqrt(1 - 2 * k * phi / (2 * Phi - 1)), rel=1e-8)
    # and the truncated quantiles stay within the ±3 std
    v = study.random.values(np.array([[0.5, 0.5, 0.5, 1e-12], [0.5, 0.5, 0.5, 1 - 1e-12]]))
    assert abs(v[:, -1] - 377.4e9).max() <= 3.0 * sigma * (1 + 1e-9)


@pytest.mark.parametrize("entry, setting, words", [
    ('"train.all.m_c" = { distribution = "normal", cov = 0.10 }',
     "random.parameters.train.all.m_c", "must be finite"),
    ('"bridge.damping_ratio" = { distribution = "lognormal", mean = 0.01, cov = 0.3 }',
     "random.parameters.bridge.damping_ratio", "must be finite"),
    ('"bridge.damping_ratio" = { distribution = "normal", cov = 0.5, truncate = 3.0 }',
     "random.parameters.bridge.damping_ratio", "in [0, 1)"),
    ('"bridge.EI_y" = { distribution = "uniform", low = -1.0, high = 2.0 }',
     "random.parameters.bridge.EI_y", "positive"),
    ('"train.cars.2.c2z" = { distribution = "normal", std = 1.0e5, truncate = 3.0 }',
     "random.parameters.train.cars.2.c2z", "non-negative"),
    ('"train.all.L_c" = { distribution = "normal", cov = 0.01, truncate = 1.0 }',
     "random.parameters.train.all.L_c", "may be random"),
    ('"bridge.n_modes" = { distribution = "normal", cov = 0.01, truncate = 1.0 }',
     "random.parameters.bridge.n_modes", "may be random"),
    ('"train.cars.9.m_c" = { distribution = "normal", cov = 0.01, truncate = 1.0 }',
     "random.parameters.train.cars.9.m_c", "car number"),
    ('"bridge.EI_y" = { distribution = "weibull", cov = 0.01 }',
     "random.parameters.bridge.EI_y.distribution", "one of"),
    ('"bridge.EI_y" = { distribution = "uniform", low = 1.0, high = 2.0, truncate = 1.0 }',
     "random.parameters.bridge.EI_y.truncate", "bounded"),
    ('"bridge.EI_y" = { distribution = "normal", cov = 0.1, std = 1.0 }',
     "random.parameters.bridge.EI_y.cov", "give one"),
    ('"bridge.EI_y" = { distribution = "normal", truncate = 1.0 }',
     "random.parameters.bridge.EI_y", "std or cov"),
    ('"bridge.EI_y" = { distribution = "normal", cov = 0.1, sigma = 1.0 }',
     "random.parameters.bridge.EI_y.sigma", "not a key"),
])
def test_bad_entries_name_the_setting(tmp_path, entry, setting, words):
    with pytest.raises(StudyError) as info:
        _study(tmp_path, "[random.parameters]\n" + entry + "\n")
    assert info.value.setting == setting
    assert words in str(info.value)


def test_overlap_refused(tmp_path):
    with pytest.raises(StudyError, match="sets train.cars.3.m_c"):
        _study(tmp_path, """
[random.parameters]
"train.all.m_c" = { distribution = "normal", cov = 0.1, truncate = 3.0 }
"train.cars.3.m_c" = { distribution = "normal", cov = 0.1, truncate = 3.0 }
""")


def test_cli_exit_2_names_the_entry(tmp_path, capsys):
    from orchestrator.cli.main import main

    (tmp_path / "bad.toml").write_text(
        '[random.parameters]\n"train.all.m_c" = { distribution = "normal", cov = 0.1 }\n')
    code = main(["pdem", "--config", str(tmp_path / "bad.toml"), "--engine", "monolithic",
                 "--out", str(tmp_path / "r.h5")])
    assert code == 2
    assert "random.parameters.train.all.m_c" in capsys.readouterr().err


def test_apply_changes_only_the_parameters(tmp_path):
    study = _study(tmp_path, EXAMPLE)
    r = study.random
    values = r.values(np.array([[0.1, 0.9, 0.3, 0.7]]))[0]
    sample = r.apply(study, values)
    assert [c["m_c"] for c in sample.train.cars] == pytest.approx(list(values[:8]))
    assert sample.train.cars[2]["k2z"] == values[8]
    assert sample.bridge.damping_ratio == values[9] and sample.bridge.EI_y == values[10]
    assert sample.train.cars[3]["k2z"] == study.train.cars[3]["k2z"]
    assert sample.run == study.run and sample.toml_text == study.toml_text


def test_round_trip_through_the_stored_text(tmp_path):
    import tomllib

    from orchestrator.config.study import study_from_dict

    study = _study(tmp_path, EXAMPLE)
    again = study_from_dict(tomllib.loads(study.stored_toml_text))
    u = np.array([[0.2, 0.4, 0.6, 0.8]])
    assert np.array_equal(again.random.values(u), study.random.values(u))


@pytest.mark.parametrize("m", [2, 3])
def test_gauss_hermite_parameter_points_integrate_polynomials_in_xi_exactly(m):
    """The ``gauss-hermite`` product rule: ``E[ξ^j] = 0, 1, 0, 3, 0, 15`` for the standard normal
    (moments of N(0, 1)) up to degree ``2m − 1``, for every coordinate and the products of two,
    with probabilities that sum to one; ``K`` not an ``m^d`` is refused, naming the setting."""
    from scipy import stats

    from orchestrator.analysis.parameters import parameter_points

    u, p = parameter_points("gauss-hermite", m ** 3, 3)
    assert u.shape == (m ** 3, 3) and np.all((u > 0) & (u < 1))
    assert p.sum() == pytest.approx(1.0, abs=1e-15)
    xi = stats.norm.ppf(u)
    normal_moments = {0: 1.0, 1: 0.0, 2: 1.0, 3: 0.0, 4: 3.0, 5: 0.0}
    for j in range(2 * m):
        for c in range(3):
            assert p @ xi[:, c] ** j == pytest.approx(normal_moments[j], abs=1e-12), (j, c)
    assert p @ (xi[:, 0] * xi[:, 1]) == pytest.approx(0.0, abs=1e-14)
    assert p @ (xi[:, 0] ** 2 * xi[:, 2] ** 2) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(StudyError, match="parameter_points"):
        parameter_points("gauss-hermite", 10, 3)
