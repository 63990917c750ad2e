"""One colour per method, the same in every notebook and report figure.

The methods the paper compares (and the baselines beside them) keep one colour
wherever they are drawn, so that a reader who learnt "R-Pose is blue" in
notebook 04 reads notebook 05's bars without a legend hunt. Colours are
matplotlib's default cycle (``"C0"`` ...) given as hex strings, so plotly and
OpenCV code can use them too.
"""

from __future__ import annotations

from rposelib.errors import ConfigError

#: Method label (as :data:`rposelib.pose3d.regressor.VARIANT_LABELS` spells it) -> colour.
METHOD_COLOURS: dict[str, str] = {
    "Ground truth": "#000000",
    "Lifted only": "#7f7f7f",
    "R-Pose": "#1f77b4",
    "R-Pose*": "#ff7f0e",
    "R-Pose⁻": "#2ca02c",
    "C-Reg": "#d62728",
    "Marginal": "#9467bd",
    "Prior": "#1f77b4",
    "Dummy": "#8c564b",
}


def method_colour(name: str) -> str:
    """Hex colour ``"#rrggbb"`` of a method label (see :data:`METHOD_COLOURS`).

    Raises:
        ConfigError: ``name`` is not a known method label (the message lists them).
    """
    try:
        return METHOD_COLOURS[name]
    except KeyError:
        raise ConfigError(
            f"no colour for method {name!r}; known methods: {sorted(METHOD_COLOURS)}"
        ) from None
