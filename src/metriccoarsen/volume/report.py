"""The ``info`` dictionary (CONTRACT.md, ``info --json``)."""

from __future__ import annotations

from ..model.geometry import quality_summary


def mesh_info(mesh, *, format: str | None = None, orientation: float | None = None) -> dict:
    """Counts, zones and quality of ``mesh`` as a JSON-ready dict."""
    q = quality_summary(mesh, orientation=orientation)
    return {
        "format": format,
        "dimension": mesh.dim,
        "points": mesh.n_points,
        "cells": mesh.cell_counts(),
        "boundary_faces": mesh.facet_counts(),
        "zones": mesh.zone_counts(),
        "inverted_cells": q["inverted_cells"],
        "min_scaled_jacobian": round(q["min_scaled_jacobian"], 6),
        "max_aspect_ratio": round(q["max_aspect_ratio"], 6),
    }
