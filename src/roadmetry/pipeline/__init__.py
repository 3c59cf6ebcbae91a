# SPDX-License-Identifier: BSD-3-Clause
"""The orchestrator: the survey's steps in the order of the method."""
