"""The paper's study in simulation: stages of resumable cells, a runner, and the report."""
