"""Tests of the Galaxea A1 follower against an in-process fake A1 Runtime."""
