"""Reference policies (the paper expert and simple baselines) share one interface; see later modules."""
