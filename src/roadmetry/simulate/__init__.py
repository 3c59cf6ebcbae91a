# SPDX-License-Identifier: BSD-3-Clause
"""Synthetic roads with exact ground truth.

``alignment`` lays the road out on the map (straights, circular arcs, clothoids);
``surface`` gives its height in the road frame (grade with crest and sag curves,
crown or one-way cross slope, superelevation, ruts, settlements, potholes and
ISO 8608 roughness); ``truth`` computes the measures the pipeline should find
from the noise-free surface. Sensors and clutter build on these.
"""
