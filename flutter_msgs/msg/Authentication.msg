# Authentication of one control message (docs/security.md), as MAVLink 2 signs its packets.
# The receiver refuses the message unless the tag verifies with the sender's key, the sender
# may use the channel (topic or service), and the counter is above the last one it accepted
# from that sender on that channel. Unsecured runs send an empty sender and a zero tag.

# Identity of the sender: "plant", "str", "supervisor" or "operator".
string sender

# Sender's message counter: strictly increasing over all its messages (it starts at the
# sender's wall clock in microseconds, so it keeps increasing across a restart) [-].
uint64 counter

# HMAC-SHA256 with the sender's key over (protocol label, channel, sender, counter, every
# other field of the message), truncated to its first 16 bytes.
uint8[16] tag
