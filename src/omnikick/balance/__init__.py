"""Balance: ZMP estimation, the CoM Kalman observer and the ZMP preview controller (DESIGN §3.1, §3.2)."""

from omnikick.balance.observer import ComKalmanFilter, ObserverNoise
from omnikick.balance.preview import (
    DEFAULT_PREVIEW_STEPS,
    PreviewController,
    PreviewGains,
    cart_table_model,
    preview_gains,
)
from omnikick.balance.zmp import GRAVITY_MPS2, cart_table_zmp, fsr_zmp

__all__ = [
    "DEFAULT_PREVIEW_STEPS",
    "GRAVITY_MPS2",
    "ComKalmanFilter",
    "ObserverNoise",
    "PreviewController",
    "PreviewGains",
    "cart_table_model",
    "cart_table_zmp",
    "fsr_zmp",
    "preview_gains",
]
