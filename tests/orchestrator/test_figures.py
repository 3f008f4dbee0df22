"""The stochastic figures show the distribution: rendered from a tiny study and checked panel by
panel, not only for the files' existence.

Every figure kind is drawn (density with the GPDEE, density of an index channel without one,
density from an MCS histogram, slices with the MCS histogram overlaid, extreme value by the
Gaussian closure and by the points' own maxima), each ``Figure`` is caught as it is saved, and
its axes are checked against the result file's own datasets, with quantiles computed here with
NumPy, not by the figure code:

* the plotted range contains the 1 % and 99 % quantiles of what the panel shows, at every
  instant where the response is random (std above 5 % of its peak and above one cell of the
  density's grid);
* the range is zoomed to the distribution: at most four times the width of its 0.1–99.9 %
  quantile band (the figures before this check spanned 10 to 13 times it, from zero to the
  maximum);
* the axis labels name the channel's quantity, the phrase of its ``description`` attribute (no
  "deflection" on a car body);
* no panel is empty and no warning is raised while drawing.
"""

from __future__ import annotations

import warnings

import h5py
import numpy as np
import pytest
from matplotlib.figure import Figure

from orchestrator.cli.main import main
from orchestrator.report import figures

from .conftest import TINY

#: The random-function version of the CLI tests' tiny study (2 × 12 + 1 = 25 Θ points): the
#: closure estimates the recorded channels' maxima, the points' own maxima the indices'.
RF = TINY.replace('representation = "shf"\n', 'representation = "random-function"\n'
                  "wavenumbers = 12\n")

#: What each channel's labels must say, as its ``description`` attribute says it.
QUANTITY = {"bridge.span1.mid.z": "vertical deflection", "car1.body.z": "vertical displacement",
            "bridge.span1.mid.az": "vertical acceleration", "car1.body.az": "vertical acceleration",
            "unloading": "wheel unloading ratio", "Q_over_P": "derailment quotient",
            "lateral_force": "wheelset lateral force", "sperling_z": "Sperling ride index W_z",
            "sperling_y": "Sperling ride index W_z", "comfort": "comfort index"}

#: Every figure kind: deck and car-body channels with a GPDEE density and the closure, a
#: one-sided index and two-sided ones with the points' own maxima and a kernel density.
CHANNELS = ("bridge.span1.mid.z,bridge.span1.mid.az,car1.body.z,car1.wheelset1.unloading,"
            "car1.wheelset1.Q_over_P,car1.body.sperling_z")

ZOOM = 4.0


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """PDEM (25 Θ points) and MCS (40 samples) files of the tiny study, and every figure of
    the PDEM file with the MCS overlaid and of the MCS file alone: path → Figure."""
    d = tmp_path_factory.mktemp("figures")
    (d / "rf.toml").write_text(RF)
    common = ["--config", str(d / "rf.toml"), "--engine", "monolithic", "--workers", "1",
              "--channels", CHANNELS]
    assert main(["-q", "pdem", *common, "--out", str(d / "pdem.h5")]) == 0
    assert main(["-q", "mcs", *common, "--samples", "40", "--seed", "4",
                 "--out", str(d / "mcs.h5")]) == 0
    caught: dict = {}
    original = Figure.savefig

    def catch(self, fname, *args, **kwargs):
        caught[str(fname)] = self
        return original(self, fname, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp, warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        mp.setattr(Figure, "savefig", catch)
        figures.plot_stochastic(d / "pdem.h5", d / "pdem_figs", mcs=d / "mcs.h5")
        figures.plot_stochastic(d / "mcs.h5", d / "mcs_figs")
    return {"dir": d, "figures": caught, "warnings": [str(w.message) for w in seen]}


def _name(stem: str, names) -> str:
    """The channel of a figure file stem (underscores in index names survive)."""
    return next(n for n in names if n.replace(".", "_") == stem)


def _figures(rendered, source: str, kind: str):
    with h5py.File(rendered["dir"] / f"{source}.h5", "r") as f:
        names = list(f["channels"])
    out = []
    for path, fig in rendered["figures"].items():
        if f"/{source}_figs/" in path and path.endswith(f"_{kind}.png"):
            stem = path.rsplit("/", 1)[-1].removesuffix(f"_{kind}.png")
            out.append((_name(stem, names), fig))
    assert out, (source, kind)
    return out


def _panel(fig, prefix: str):
    hits = [ax for ax in fig.axes if ax.get_title().startswith(prefix)]
    assert len(hits) == 1, (prefix, [ax.get_title() for ax in fig.axes])
    return hits[0]


def _weighted_quantiles(x: np.ndarray, w: np.ndarray, q) -> np.ndarray:
    order = np.argsort(x)
    cdf = np.cumsum(w[order]) - 0.5 * w[order]
    return np.interp(q, cdf, x[order])


def _grid_quantiles(grid: np.ndarray, pdf: np.ndarray, q) -> np.ndarray:
    """Quantiles of a cell-averaged density on a uniform grid (each row its own mass)."""
    dx = grid[1] - grid[0]
    edges = np.append(grid - dx / 2, grid[-1] + dx / 2)
    cdf = np.hstack([np.zeros((pdf.shape[0], 1)), np.cumsum(np.clip(pdf, 0, None), axis=1)])
    cdf /= cdf[:, -1:]
    return np.array([np.interp(q, c, edges) for c in cdf])


def _scale(unit: str) -> float:
    return {"m": 1e3, "N": 1e-3}.get(unit, 1.0)


def _instants(f, name: str):
    """Per density instant: the 0.1, 1, 99, 99.9 % quantiles, mean and std of the channel [SI],
    from the GPDEE density if stored, else the MCS histogram, else the weighted samples;
    and where the response is random: std above 5 % of its peak and above one cell of the
    density's grid (no shape narrower than a cell can be drawn)."""
    g = f[f"channels/{name}"]
    t = f["time"][()]
    q = (0.001, 0.01, 0.99, 0.999)
    cell = 0.0
    if "pdf" in g:
        tk = g["pdf_time"][()]
        qs = _grid_quantiles(g["pdf_grid"][()], g["pdf"][()], q)
        cell = g["pdf_grid"][1] - g["pdf_grid"][0]
    elif "hist" not in g:
        steps = np.arange(0, t.size, 7)
        tk = t[steps]
        x = g["samples"][()][:, steps].astype(float)
        w = f["probabilities"][()]
        qs = np.array([_weighted_quantiles(x[:, j], w, q) for j in range(steps.size)])
    else:
        edges = g["hist_edges"][()]
        tk = g["hist_time"][()]
        qs = _grid_quantiles(0.5 * (edges[1:] + edges[:-1]), g["hist"][()], q)
        cell = edges[1] - edges[0]
    mean = np.interp(tk, t, g["mean"][()])
    std = np.interp(tk, t, g["std"][()])
    return qs, mean, std, (std > 0.05 * std.max()) & (std > cell)


def _contains(lim, lo, hi, what):
    a, b = sorted(lim)
    assert a <= lo and hi <= b, f"{what}: range {a:.4g}..{b:.4g} misses {lo:.4g}..{hi:.4g}"


def _zoomed(lim, width, what):
    a, b = sorted(lim)
    assert b - a <= ZOOM * width, \
        f"{what}: range {b - a:.4g} wide for a distribution {width:.4g} wide (0.1–99.9 %)"


def _check_labels(fig, name: str, description: str):
    key = name if name in QUANTITY else name.rsplit(".", 1)[-1]
    phrase = QUANTITY[key]
    assert phrase in description, (name, description)  # the table says what the file says
    labels = [t for ax in fig.axes for t in (ax.get_xlabel(), ax.get_ylabel(),
                                             getattr(ax, "get_zlabel", lambda: "")())]
    assert any(phrase in s for s in labels), (name, labels)
    if not name.startswith("bridge"):
        assert not any("deflection" in s for s in labels), (name, labels)


def _check_not_empty(fig, path):
    for ax in fig.axes:
        drawn = [ln for ln in ax.lines if np.isfinite(np.asarray(ln.get_ydata(), float)).any()]
        assert drawn or ax.collections or ax.patches, f"{path}: empty panel {ax.get_title()!r}"


def test_no_warnings_while_drawing(rendered):
    assert rendered["warnings"] == []


def test_every_panel_has_data(rendered):
    # PDEM: 6 density, 3 slices, 6 extreme; MCS: 6 density, 6 extreme
    assert len(rendered["figures"]) == 27
    for path, fig in rendered["figures"].items():
        _check_not_empty(fig, path)


@pytest.mark.parametrize("source", ["pdem", "mcs"])
def test_density_panels_cover_and_zoom_to_the_distribution(rendered, source):
    with h5py.File(rendered["dir"] / f"{source}.h5", "r") as f:
        for name, fig in _figures(rendered, source, "density"):
            s = _scale(f[f"channels/{name}"].attrs["unit"])
            qs, mean, std, random = _instants(f, name)
            qs, mean, std = s * qs[random], s * mean[random], s * std[random]
            # (a): the standardised density over u = (x − mean) / std
            u = (qs - mean[:, None]) / std[:, None]
            ax = _panel(fig, "(a)")
            _contains(ax.get_ylim(), u[:, 1].min(), u[:, 2].max(), f"{name} (a)")
            _zoomed(ax.get_ylim(), np.max(u[:, 3] - u[:, 0]), f"{name} (a)")
            # (b): the density of x − mean, in the unit of the figure
            ax = _panel(fig, "(b)")
            dev = qs - mean[:, None]
            _contains(ax.get_ylim(), dev[:, 1].min(), dev[:, 2].max(), f"{name} (b)")
            _zoomed(ax.get_ylim(), np.max(dev[:, 3] - dev[:, 0]), f"{name} (b)")
            # (c): the mean and, where the band is the stored density's own, its 1–99 % band
            ax = _panel(fig, "(c)")
            m = s * f[f"channels/{name}/mean"][()]
            _contains(ax.get_ylim(), m.min(), m.max(), f"{name} (c)")
            if "pdf" in f[f"channels/{name}"] or "hist" in f[f"channels/{name}"]:
                _contains(ax.get_ylim(), qs[:, 1].min(), qs[:, 2].max(), f"{name} (c)")
            _check_labels(fig, name, f[f"channels/{name}"].attrs["description"])


def test_slices_cover_each_instant_on_one_width(rendered):
    with h5py.File(rendered["dir"] / "pdem.h5", "r") as f:
        w = f["probabilities"][()]
        front = f["front_position"][()]
        for name, fig in _figures(rendered, "pdem", "pdf_slices"):
            g = f[f"channels/{name}"]
            s = _scale(g.attrs["unit"])
            panels = [ax for ax in fig.axes if ax.get_title().startswith("front at")]
            assert len(panels) == 4
            widths, bands = [], []
            for ax in panels:
                xk = float(ax.get_title().split()[2])
                k = int(np.argmin(np.abs(g["pdf_front_position"][()] - xk)))
                qs = s * _grid_quantiles(g["pdf_grid"][()], g["pdf"][()][k:k + 1],
                                         (0.001, 0.01, 0.99, 0.999))[0]
                step = int(np.argmin(np.abs(front - xk)))
                x = s * g["samples"][()][:, step].astype(float)
                qx = _weighted_quantiles(x, w, (0.01, 0.99))
                _contains(ax.get_xlim(), min(qs[1], qx[0]), max(qs[2], qx[1]), f"{name} {xk}")
                bands.append(max(qs[3], x.max()) - min(qs[0], x.min()))
                widths.append(np.diff(ax.get_xlim())[0])
            # one width for all panels, zoomed to the widest distribution among them
            np.testing.assert_allclose(widths, widths[0], rtol=1e-9)
            _zoomed(panels[0].get_xlim(), max(bands), f"{name} slices")
            _check_labels(fig, name, g.attrs["description"])


@pytest.mark.parametrize("source", ["pdem", "mcs"])
def test_extreme_value_on_the_range_of_its_distribution(rendered, source):
    estimators = set()
    with h5py.File(rendered["dir"] / f"{source}.h5", "r") as f:
        w = f["probabilities"][()]
        for name, fig in _figures(rendered, source, "extreme"):
            e = f[f"channels/{name}/extreme"]
            s = _scale(f[f"channels/{name}"].attrs["unit"])
            estimators.add(str(e.attrs["estimator"]))
            # what the figure shows: the histogram of the closure's maxima, or the stored
            # extreme-value density; both with the maxima they rest on marked under the axis
            if "closure_maxima" in e:
                m = s * e["closure_maxima"][()]
                qm = _weighted_quantiles(m, np.full(m.size, 1 / m.size), (0.01, 0.99))
                lo, hi = qm
            else:
                m = s * e["maxima"][()]
                qm = _weighted_quantiles(m, w, (0.01, 0.99))
                qp = s * _grid_quantiles(e["grid"][()], e["pdf"][()][None, :],
                                         (0.001, 0.01, 0.99, 0.999))[0]
                lo, hi = min(qm[0], qp[1]), max(qm[1], qp[2])
                m = np.concatenate([m, qp[[0, 3]]])
            qs = np.array([m.min(), lo, hi, m.max()])
            ax = fig.axes[0]
            _contains(ax.get_xlim(), qs[1], qs[2], f"{name} extreme")
            limits = s * e["limits"][()]
            near = [v for v in limits if qs[0] - 2 * (qs[3] - qs[0]) <= v
                    <= qs[3] + 2 * (qs[3] - qs[0])]
            width = max([qs[3]] + near) - min([qs[0]] + near)
            _zoomed(ax.get_xlim(), width, f"{name} extreme")
            text = "\n".join(t.get_text() for t in fig.texts)
            assert "estimator:" in text, name
            # every limit is drawn in range or named, with its probability or "not resolved"
            assert text.count("P(max >") == limits.size, (name, text)
            _check_labels(fig, name, f[f"channels/{name}"].attrs["description"])
    # a random-function PDEM file's indices, too, come from the closure (paths of their inputs)
    assert estimators == ({"gaussian-closure"} if source == "pdem" else {"samples"})


def test_an_exceedance_resting_on_few_points_is_not_claimed():
    """Fewer than RESOLVED_COUNT points beyond a limit: no probability is printed; otherwise
    the binomial standard error sqrt(P (1 − P) / n_eff)."""
    assert figures._exceedance_text(1 / 301, 1, 301, 301.0, "points").startswith("not resolved")
    text = figures._exceedance_text(0.1, 30, 300, 300.0, "points")
    assert text.startswith("0.1 ± 0.017")


def test_figures_drawn_by_two_workers_equal_those_drawn_here(rendered, tmp_path):
    """``plot_stochastic(pool=...)`` (what ``trainbridge pdem --figures`` does with workers)
    writes the same files, byte for byte, in the same order as the serial call."""
    from pdem.study import WorkerPool

    d = rendered["dir"]
    serial = figures.plot_stochastic(d / "pdem.h5", tmp_path / "serial", mcs=d / "mcs.h5")
    with WorkerPool(2) as pool:
        pooled = figures.plot_stochastic(d / "pdem.h5", tmp_path / "pooled", mcs=d / "mcs.h5",
                                         pool=pool)
    assert [p.name for p in pooled] == [p.name for p in serial]
    assert len(serial) >= 13  # density, slices and extreme figures of six channels
    for a, b in zip(serial, pooled):
        assert a.read_bytes() == b.read_bytes(), a.name
