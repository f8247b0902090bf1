"""From a lab's recording to measurements: bags and logs read, still poses found, clocks aligned."""
