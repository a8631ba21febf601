"""The geomagnetic field on the projected plane of the region: IGRF-14 through ppigrf (the paper's) or
WMMHR2025 with its crust, synthesised from the ``wmmhr`` package's coefficients (:mod:`.models`)."""

from geomagnav.field.grid import FieldGrid, GridBoundsError, GridSpec
from geomagnav.field.igrf import FieldElements, igrf_ned
from geomagnav.field.models import FIELD_MODELS, FieldModel, field_ned
from geomagnav.field.region import Region
from geomagnav.field.wmmhr import wmmhr_ned

__all__ = ["FIELD_MODELS", "FieldElements", "FieldGrid", "FieldModel", "GridBoundsError", "GridSpec", "Region",
           "field_ned", "igrf_ned", "wmmhr_ned"]
