"""Hardware fakes that speak the real protocols; tests and the fake cell use them. cellctl never imports this."""
