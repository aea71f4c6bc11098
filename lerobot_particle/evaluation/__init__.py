"""Evaluation on the gym_pour environments: grid evaluation and its reports."""
