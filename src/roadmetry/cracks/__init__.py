# SPDX-License-Identifier: BSD-3-Clause
"""Cracks from images: the classical line detector (:mod:`roadmetry.cracks.ridge`), the
cracking ratio and crack length of a mask (:mod:`roadmetry.cracks.mesh`), and the scores
against a truth mask (:mod:`roadmetry.cracks.score`)."""
