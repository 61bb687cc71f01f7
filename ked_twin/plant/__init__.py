"""The recording generator: "the real machine" for tests and bags/, never seen by the analysis."""
