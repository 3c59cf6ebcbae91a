# SPDX-License-Identifier: BSD-3-Clause
"""The road: trajectories and centrelines (``path``, ``centreline``), the straightened road
frame of station s and offset t (``frame``) and the station windows the survey is processed
in (``windows``)."""
