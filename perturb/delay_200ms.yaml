# 200 ms pure delay on both commands: the delay-compensation check (docs/envelope.md)
delay_s: 0.2
