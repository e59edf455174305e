"""Tests of platoon_design.tolerance, one file per module of the package."""
