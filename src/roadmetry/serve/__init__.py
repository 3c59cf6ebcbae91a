# SPDX-License-Identifier: BSD-3-Clause
"""The network on a web map: ``roadmetry serve`` (:mod:`roadmetry.serve.app`), vector tiles
(:mod:`roadmetry.serve.tiles`) from the network database read only
(:mod:`roadmetry.serve.network`), the runs' profiles, regions and rasters
(:mod:`roadmetry.serve.runs`), the colour classes (:mod:`roadmetry.serve.legend`)."""
