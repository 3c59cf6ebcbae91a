# SPDX-License-Identifier: BSD-3-Clause
"""The HTML report of a run, with its figures (``html``)."""
