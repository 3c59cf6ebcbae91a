# SPDX-License-Identifier: BSD-3-Clause
"""The condition of each lane section: its measures, ranks, quality flags and condition
class (``sections``, ``classes``)."""
