"""auralservo: audio-based robot control from ILD and sound energy."""
