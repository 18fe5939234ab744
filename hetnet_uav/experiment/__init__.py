"""The experiment runner: build from config, train, evaluate, write CSVs and checkpoints."""
