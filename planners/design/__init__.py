"""Design of a measurement: optimal-design criteria, greedy and exchange selection, the certified bound, loads."""
