"""The paper's protocols and reported figures (Zhang et al., Sensors 2025).

Fractions and radians, as our metrics report them.
"""

from __future__ import annotations

#: Table 2 and Table 3 are run without noise and with 100 nT Gaussian noise per axis.
NOISES = ("none", "100")
#: Table 3's metrics, in its column order.
TABLE3_KEYS = ("smoothness_mse", "smoothness_mae", "heading_mse", "heading_mae")
#: Figure 12's "identical navigation task" (the paper does not name it; one of its city pairs).
DECISION_TASK = ("Luanda", "Lobito")

#: Table 2: navigator -> noise -> (SR, SPL).
TABLE2 = {"ppo-lstm": {"none": (0.957, 0.8489), "100": (0.793, 0.6589)},
          "ppo": {"none": (0.947, 0.7442), "100": (0.763, 0.5793)}}
#: Table 3 averages over its six tasks: navigator -> TABLE3_KEYS values.
TABLE3 = {"ppo-lstm": (0.0625, 0.1243, 0.0657, 0.2066), "ppo": (0.0760, 0.1499, 0.2641, 0.4297),
          "mpsc": (3.9904, 1.0835, 0.2844, 0.3269), "de": (1.1364, 0.4916, 0.6086, 0.5498)}
#: Figure 12: median decision time (s) per platform.
DECISION_S = {"Intel i7-12700": 0.06, "Jetson Nano": 0.13}
