"""The runnable motion: transitions tracked along the limb's path, chaining, order, timing and the robots' files."""
