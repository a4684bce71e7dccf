"""Target spectra of the offset optimizer: parsing, realizability checks, spectrum <-> PCF.

Units: frequency nu = |k| / sqrt(N) and distance s = r * sqrt(N) (mean point spacings), so
one target describes point sets of every size. For a stationary isotropic set
(Hankel pair, unit density):

    P(nu) = 1 + 2 pi int (g(s) - 1) J0(2 pi nu s) s ds
    g(s)  = 1 + 2 pi int (P(nu) - 1) J0(2 pi nu s) nu dnu

Specs (``trihex build lut --target SPEC``)::

    blue                         Lloyd / CCVT family (the optimizer defines the spectrum)
    step:nu0=0.45                zero power below nu0, 1 above (Heck et al. 2013)
    peak:nu0=0.45,height=2.5     zero below nu0, one smoothed peak at nu0, then 1
    radial:FILE.csv              a user radial power curve (columns nu, P)
    pcf:FILE.csv                 a user pair correlation function (columns s, g)
    points:FILE.npy              the radial spectrum measured from an (N, 2) set in [0,1)^2
    aniso:ratio=1.5,angle=0,nu0=0.45
                                 a step target stretched by an area-preserving map: the
                                 set B x is isotropic for B = R(angle) diag(sqrt(ratio),
                                 1/sqrt(ratio)) R(-angle), i.e. P(k) = P_step(|B^-T k|)
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.special import erf, j0, j1

from trihex.errors import TrihexError

#: Largest step frequency with g >= 0 everywhere: g(0) = 1 - pi nu0^2 (packing limit).
STEP_LIMIT = float(1 / np.sqrt(np.pi))
KINDS = ("blue", "step", "peak", "radial", "pcf", "points", "aniso")
NU_MAX = 12.0                  # Hankel integration range in nu ...
S_MAX = 16.0                   # ... and in s
_NU = np.linspace(0.0, NU_MAX, 6001)
_S = np.linspace(0.0, S_MAX, 4001)
G_FLOOR = -0.05                # most negative g accepted (numerical ringing allowance)


class TargetError(TrihexError):
    """A target that cannot be parsed or realized (one-line message)."""


def _trapz_weights(x: np.ndarray) -> np.ndarray:
    w = np.zeros_like(x)
    d = np.diff(x)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


def _blackman(x: np.ndarray, length: float) -> np.ndarray:
    """Right half of a Blackman window: 1 at 0, 0 at ``length``."""
    u = np.clip(x / length, 0, 1)
    return 0.42 + 0.5 * np.cos(np.pi * u) + 0.08 * np.cos(2 * np.pi * u)


def pcf_from_power(nu: np.ndarray, power: np.ndarray, s: np.ndarray = _S) -> np.ndarray:
    """g(s) of a radial power curve (P = 1 beyond its last node), tapered at the end."""
    x = _NU[_NU <= nu[-1]] if nu[-1] < NU_MAX else _NU
    p = np.interp(x, nu, power, right=1.0) - 1.0
    integrand = p * x * _blackman(x, x[-1]) * _trapz_weights(x)
    return 1.0 + 2 * np.pi * j0(2 * np.pi * np.outer(s, x)) @ integrand


def power_from_pcf(s: np.ndarray, g: np.ndarray, nu: np.ndarray = _NU) -> np.ndarray:
    """P(nu) of a radial PCF (g = 1 beyond its last node), tapered at the end."""
    x = _S[_S <= s[-1]] if s[-1] < S_MAX else _S
    h = np.interp(x, s, g, right=1.0) - 1.0
    integrand = h * x * _blackman(x, x[-1]) * _trapz_weights(x)
    return 1.0 + 2 * np.pi * j0(2 * np.pi * np.outer(nu, x)) @ integrand


@dataclass(frozen=True)
class Target:
    """A radial target (power and PCF curves) and the metric it is measured in."""
    spec: str
    kind: str
    nu: np.ndarray = field(repr=False)          # power curve nodes (empty for 'blue')
    power: np.ndarray = field(repr=False)
    s: np.ndarray = field(repr=False)           # PCF nodes
    g: np.ndarray = field(repr=False)
    matrix: np.ndarray = field(default_factory=lambda: np.eye(2), repr=False)

    @property
    def name(self) -> str:
        """Default table name: the kind, or the file stem for file targets."""
        kind, _, rest = self.spec.partition(":")
        if kind in ("radial", "pcf", "points"):
            return Path(rest).stem
        return kind

    @property
    def isotropic(self) -> bool:
        return bool(np.allclose(self.matrix, np.eye(2)))

    def power_at(self, nu: np.ndarray) -> np.ndarray:
        """Radial target power at nu (of the isotropic frame for 'aniso')."""
        return np.interp(nu, self.nu, self.power, right=1.0)

    def power_2d(self, kx: np.ndarray, ky: np.ndarray, n: float) -> np.ndarray:
        """Target power on the integer frequency grid (kx[a], ky[b]) for n points."""
        inv_t = np.linalg.inv(self.matrix).T
        k = np.stack(np.meshgrid(kx, ky, indexing="ij"), -1) @ inv_t.T
        return self.power_at(np.hypot(k[..., 0], k[..., 1]) / np.sqrt(n))

    def pcf_at(self, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self.s, self.g, right=1.0)

    def arrays(self) -> dict[str, np.ndarray]:
        """What a table stores of its target (read back by :func:`from_arrays`)."""
        return {"target_nu": self.nu, "target_power": self.power, "target_s": self.s,
                "target_g": self.g, "target_matrix": self.matrix}


def from_arrays(spec: str, arrays: dict[str, np.ndarray]) -> Target | None:
    """The target a table was built for (None for tables without a target curve)."""
    if "target_nu" not in arrays or len(arrays["target_nu"]) == 0:
        return None
    return Target(spec=spec, kind=spec.partition(":")[0], nu=arrays["target_nu"],
                  power=arrays["target_power"], s=arrays["target_s"], g=arrays["target_g"],
                  matrix=arrays["target_matrix"])


def _params(text: str, allowed: dict[str, float], kind: str) -> dict[str, float]:
    out = dict(allowed)
    for item in filter(None, text.split(",")):
        key, eq, value = item.partition("=")
        key = key.strip()
        if key not in allowed or not eq:
            raise TargetError(f"target '{kind}': unknown parameter '{item}'; expected "
                              + ", ".join(f"{k}=..." for k in allowed))
        try:
            out[key] = float(value)
        except ValueError:
            raise TargetError(f"target '{kind}': {key}={value!r} is not a number") from None
        if not np.isfinite(out[key]):
            raise TargetError(f"target '{kind}': {key} must be finite")
    return out


def _read_curve(path: str, columns: str) -> tuple[np.ndarray, np.ndarray]:
    """Two numeric columns of a CSV file (a header line is allowed)."""
    p = Path(path)
    if not p.is_file():
        raise TargetError(f"target file {path} not found")
    rows = []
    with open(p, newline="") as fh:
        for i, row in enumerate(csv.reader(fh), start=1):
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            try:
                vals = [float(c) for c in row[:2]]
            except ValueError:
                if i == 1 or not rows:
                    continue                       # header
                raise TargetError(f"{path}, line {i}: expected two numbers ({columns}), "
                                  f"got {row!r}") from None
            if len(vals) < 2:
                raise TargetError(f"{path}, line {i}: expected two columns ({columns})")
            rows.append(vals)
    if len(rows) < 4:
        raise TargetError(f"{path}: need at least 4 rows of ({columns}), found {len(rows)}")
    a = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise TargetError(f"{path}: NaN or infinite values")
    if np.any(np.diff(a[:, 0]) <= 0) or a[0, 0] < 0:
        raise TargetError(f"{path}: the first column ({columns.split(',')[0]}) must be "
                          "non-negative and strictly increasing")
    return a[:, 0], a[:, 1]


def _smooth_step(nu: np.ndarray, nu0: float, width: float) -> np.ndarray:
    return 0.5 * (1 + erf((nu - nu0) / (np.sqrt(2) * width)))


def _check_realizable(target: Target) -> Target:
    if np.any(target.power < -1e-9):
        i = int(np.argmin(target.power))
        raise TargetError(f"target '{target.spec}': negative power P = {target.power[i]:.3g} "
                          f"at nu = {target.nu[i]:.3g}; a power spectrum is >= 0")
    sel = target.s <= 8.0
    gmin = target.g[sel].min()
    if gmin < G_FLOOR:
        s_at = target.s[sel][np.argmin(target.g[sel])]
        raise TargetError(f"target '{target.spec}' is not realizable: its pair correlation "
                          f"g = {gmin:.2f} < 0 at r = {s_at:.2f} spacings (lower nu0, or "
                          "smooth the curve)")
    return target


def _radial(spec: str, kind: str, nu: np.ndarray, power: np.ndarray,
            matrix: np.ndarray | None = None) -> Target:
    return _check_realizable(Target(spec=spec, kind=kind, nu=nu, power=power, s=_S,
                                    g=pcf_from_power(nu, power),
                                    matrix=np.eye(2) if matrix is None else matrix))


def _step(spec: str, kind: str, nu0: float, matrix: np.ndarray | None = None) -> Target:
    if not 0 < nu0 <= STEP_LIMIT:
        raise TargetError(f"target '{spec}': nu0 = {nu0:g} is outside (0, {STEP_LIMIT:.3f}]; "
                          "beyond 1/sqrt(pi) the step has no point set (packing limit: "
                          "g(0) = 1 - pi nu0^2 < 0)")
    nu = _NU
    power = (nu >= nu0).astype(np.float64)
    s = np.maximum(_S, 1e-12)
    g = 1 - nu0 * j1(2 * np.pi * nu0 * s) / s          # closed form, exact
    return _check_realizable(Target(spec=spec, kind=kind, nu=nu, power=power, s=_S, g=g,
                                    matrix=np.eye(2) if matrix is None else matrix))


def points_power(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radial power curve (nu, P) measured from one point set, lightly smoothed."""
    from trihex.analysis import spectrum as sp
    spec = sp.periodogram(points, nu_max=4.0)
    nu, mean, _ = sp.radial(spec, bin_width=1.0)
    kern = np.array([0.25, 0.5, 0.25])
    smooth = np.convolve(np.pad(mean, 1, mode="edge"), kern, mode="valid")
    return np.r_[0.0, nu], np.r_[smooth[0], smooth]


def parse_target(spec: str) -> Target:
    """The target of a spec string; :class:`TargetError` names what is wrong."""
    spec = spec.strip()
    kind, _, rest = spec.partition(":")
    if kind not in KINDS:
        raise TargetError(f"unknown target '{spec}'; expected one of: blue, step:nu0=..., "
                          "peak:nu0=...,height=..., radial:FILE.csv, pcf:FILE.csv, "
                          "points:FILE.npy, aniso:ratio=...,angle=...,nu0=...")
    if kind == "blue":
        if rest:
            raise TargetError("target 'blue' takes no parameters")
        empty = np.zeros(0)
        return Target(spec="blue", kind="blue", nu=empty, power=empty, s=empty, g=empty)
    if kind == "step":
        p = _params(rest, {"nu0": 0.45}, kind)
        return _step(f"step:nu0={p['nu0']:g}", kind, p["nu0"])
    if kind == "peak":
        p = _params(rest, {"nu0": 0.45, "height": 2.5}, kind)
        if not 0 < p["nu0"] <= STEP_LIMIT:
            raise TargetError(f"target 'peak': nu0 = {p['nu0']:g} is outside (0, "
                              f"{STEP_LIMIT:.3f}] (packing limit)")
        if p["height"] < 1:
            raise TargetError(f"target 'peak': height = {p['height']:g} must be >= 1")
        nu = _NU
        power = _smooth_step(nu, p["nu0"], 0.015) * (
            1 + (p["height"] - 1) * np.exp(-0.5 * ((nu - p["nu0"] - 0.04) / 0.04) ** 2))
        return _radial(f"peak:nu0={p['nu0']:g},height={p['height']:g}", kind, nu, power)
    if kind == "aniso":
        p = _params(rest, {"ratio": 1.5, "angle": 0.0, "nu0": 0.45}, kind)
        if not 1 <= p["ratio"] <= 4:
            raise TargetError(f"target 'aniso': ratio = {p['ratio']:g} must lie in [1, 4]")
        a = np.radians(p["angle"])
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        q = np.sqrt(p["ratio"])
        matrix = rot @ np.diag([q, 1 / q]) @ rot.T
        return _step(f"aniso:ratio={p['ratio']:g},angle={p['angle']:g},nu0={p['nu0']:g}",
                     kind, p["nu0"], matrix)
    if not rest:
        raise TargetError(f"target '{kind}' needs a file: {kind}:FILE")
    if kind == "radial":
        nu, power = _read_curve(rest, "nu,P")
        if nu[-1] < 1.0:
            raise TargetError(f"{rest}: the curve must reach nu >= 1 (it ends at {nu[-1]:g}); "
                              "beyond its last row P is taken as 1")
        if np.any(power < 0):
            i = int(np.argmin(power))
            raise TargetError(f"{rest}: negative power P = {power[i]:g} at nu = {nu[i]:g}")
        return _radial(spec, kind, nu, power)
    if kind == "pcf":
        s, g = _read_curve(rest, "r,g")
        if np.any(g < 0):
            i = int(np.argmin(g))
            raise TargetError(f"{rest}: negative pair correlation g = {g[i]:g} at r = {s[i]:g}")
        if s[-1] < 2.0 or abs(g[-1] - 1) > 0.2:
            raise TargetError(f"{rest}: g must reach r >= 2 spacings and end near 1 (ends at "
                              f"r = {s[-1]:g}, g = {g[-1]:g}); r is in mean spacings 1/sqrt(N)")
        power = np.maximum(power_from_pcf(s, g), 0.0)
        return _check_realizable(Target(spec=spec, kind=kind, nu=_NU, power=power, s=_S,
                                        g=np.interp(_S, s, g, right=1.0)))
    path = Path(rest)
    if not path.is_file():
        raise TargetError(f"target file {rest} not found")
    try:
        pts = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise TargetError(f"{rest}: not a readable .npy array ({exc})") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 64:
        raise TargetError(f"{rest}: expected an (N, 2) array with N >= 64, got shape {pts.shape}")
    pts = pts.astype(np.float64)
    if not np.all(np.isfinite(pts)) or pts.min() < 0 or pts.max() >= 1:
        raise TargetError(f"{rest}: points must be finite and lie in [0, 1)^2")
    nu, power = points_power(pts)
    return _radial(spec, kind, nu, power)
