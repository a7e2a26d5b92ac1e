"""The coordinate reference system a LAS/LAZ header declares, for the outlines written beside it.

No reprojection: a survey's results stay in its own coordinates. The CRS is
read from the header's VLRs (the OGC WKT record 2112 of LAS 1.4, else the
GeoTIFF keys 34735 of LAS 1.0-1.3: a projected or geographic EPSG code)
and written as GeoJSON's legacy (2008) ``crs`` member, which GDAL and so
QGIS read, and as a ``.prj`` file of WKT beside the GeoJSON (from the
header's WKT, or from the EPSG code through pyproj when it is installed).
"""

from __future__ import annotations

import os
import re

__all__ = ["las_crs", "geojson_crs", "prj_text"]

_WKT_RECORD = 2112
_GEOKEYS_RECORD = 34735
_PROJECTED_KEY, _GEOGRAPHIC_KEY = 3072, 2048
#: The last AUTHORITY["EPSG","n"] (WKT1) or ID["EPSG",n] (WKT2) of a WKT string: its own code.
_EPSG = re.compile(r'(?:AUTHORITY|ID)\[\s*"EPSG"\s*,\s*"?(\d+)"?\s*\]', re.IGNORECASE)


def las_crs(path) -> dict | None:
    """``{"wkt": str or None, "epsg": int or None}`` of the LAS/LAZ file at ``path``, or None
    when its header declares no CRS."""
    import laspy

    with laspy.open(os.fspath(path)) as reader:
        vlrs = list(reader.header.vlrs) + list(getattr(reader.header, "evlrs", None) or [])
    wkt = epsg = None
    for v in vlrs:
        if getattr(v, "user_id", "").rstrip("\0") != "LASF_Projection":
            continue
        if v.record_id == _WKT_RECORD:
            text = getattr(v, "string", None)
            if isinstance(text, bytes):
                text = text.decode("utf-8", "replace")
            wkt = (text or "").rstrip("\0").strip() or None
        elif v.record_id == _GEOKEYS_RECORD:
            keys = {int(k.id): k for k in getattr(v, "geo_keys", [])}
            for kid in (_PROJECTED_KEY, _GEOGRAPHIC_KEY):  # a projected CRS before its datum's
                k = keys.get(kid)
                if k is not None and k.tiff_tag_location == 0 and 1024 <= k.value_offset <= 32766:
                    epsg = int(k.value_offset)
                    break
    if wkt is not None and epsg is None:
        codes = _EPSG.findall(wkt)
        epsg = int(codes[-1]) if codes else None
    if wkt is None and epsg is None:
        return None
    return {"wkt": wkt, "epsg": epsg}


def geojson_crs(crs: dict | None) -> dict | None:
    """The legacy GeoJSON ``crs`` member (a named CRS) of ``crs``, or None without an EPSG code."""
    if not crs or crs.get("epsg") is None:
        return None
    return {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{int(crs['epsg'])}"}}


def prj_text(crs: dict | None) -> str | None:
    """The WKT of a ``.prj`` file: the header's own, else the EPSG code's through pyproj (None
    when neither is at hand)."""
    if not crs:
        return None
    if crs.get("wkt"):
        return crs["wkt"]
    try:
        import pyproj
    except ImportError:
        return None
    return pyproj.CRS.from_epsg(int(crs["epsg"])).to_wkt(pyproj.enums.WktVersion.WKT1_ESRI)
