# SPDX-License-Identifier: BSD-3-Clause
"""The road surface in the road frame: the grid (``grid``), passes aligned to one another
(``align``), reference surfaces and the deviation from them (``reference``, ``deviation``),
lanes and markings (``lanes``), deformation regions (``deformation``, ``dbscan``)."""
