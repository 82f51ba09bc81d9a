"""The stored chi-square quantiles are scipy's, to the bit."""

from __future__ import annotations

import numpy as np
from scipy.special import chdtri

from reflectorcli.localize import chi2_table
from reflectorcli.localize.localizer import _ALPHA, Localizer


def test_table_is_scipys_chdtri():
    want = np.concatenate([[np.inf], chdtri(np.arange(1, 4097), chi2_table.ALPHA)])
    assert np.array_equal(chi2_table.TABLE, want)
    assert chi2_table.GATE == float(chdtri(2, chi2_table.ALPHA))
    assert np.array_equal(chi2_table.generate(), want)


def test_localizer_uses_the_table_of_its_alpha():
    loc = Localizer([(0, 2), (2, 2), (1, 3)], range_std_m=0.01, bearing_std_rad=0.002)
    assert _ALPHA == chi2_table.ALPHA
    assert loc._chi2_table is chi2_table.TABLE and loc._chi2_gate == chi2_table.GATE
