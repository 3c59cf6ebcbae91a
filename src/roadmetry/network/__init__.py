# SPDX-License-Identifier: BSD-3-Clause
"""The network over time: the database of surveys with sections matched across them and
their trends (``database``), comparison with a reference survey (``compare``) or a reference
cloud (``cloudcompare``)."""
