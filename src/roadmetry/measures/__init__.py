# SPDX-License-Identifier: BSD-3-Clause
"""The measures of the profiles: transverse and longitudinal profiles (``profiles``), rut
depth (``rutting``), IRI/MRI/HRI (``iri``), ride quality (``ride``) and the MCI (``mci``).
Pure functions over arrays."""
