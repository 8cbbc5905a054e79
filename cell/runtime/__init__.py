"""The product runtime: the PackML state machine, its control over zenoh, the pair loop, the production log and the controller that drives them."""
