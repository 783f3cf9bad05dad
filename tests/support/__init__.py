"""Helpers the tests share: datasets on disk and a local Hub server."""
