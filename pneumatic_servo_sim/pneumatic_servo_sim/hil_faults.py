"""
Misbehaviours of the emulated I/O board, switched on by tests of the host side.

:class:`BoardFaults` is the part of :class:`~pneumatic_servo_sim.hil_emulator.BoardEmulator`
that turns a correct reply into a wrong one: lost, late (a stale sequence number), buried
under a flood of stale frames or garbage, corrupt, cut short, or acknowledging another
voltage than the one applied. A real board's link fails in these ways (noise, a reset
board, a firmware bug); the host must survive each of them with a failed transaction,
never a hang or another exception.
"""

from pneumatic_servo_sim.hardware import serial_protocol as proto

#: One-shot faults the chaos mode picks from (see :class:`BoardFaults`).
CHAOS_FAULTS = ('drop', 'corrupt', 'stale', 'truncate', 'flood', 'garbage', 'wrong_ack',
                'status_bits', 'drop_request')
#: Stale frames of one flood, and of each chunk the serving thread sends while flooding.
FLOOD_FRAMES = 32
#: Noise that the garbage fault sends (not a frame; the newline ends it).
GARBAGE = b'\x00\xff+1 2_500_000\t*0x29 \x7f garbage\n'


def seal(body):
    """Return the bytes of a frame of ``body`` (text the codec does not check) with its CRC."""
    return proto.seal(body.encode('ascii'))


class BoardFaults:
    """
    Fault switches of the emulated board; all off by default.

    While set:
        silent: frames are read and acted on but never answered.
        flood: that many stale-sequence ``P`` frames go before each reply.
        flooding: the serving thread (:class:`~pneumatic_servo_sim.hil_emulator.HilEmulator`)
            keeps the line full of stale frames, unprompted.
        garbage: these bytes go before each reply (noise on the line).
        wrong_ack_uv: ``A`` frames report the applied voltage this far off, uV.
        status_bits: these bits are set in the status of every ``P`` and ``A`` frame (bits
            the protocol does not define, for instance).
        chaos: None, or ``(random.Random, probability)``: each reply suffers, with that
            probability, one of :data:`CHAOS_FAULTS` drawn at random.

    For the next so many replies (counts, decremented as used):
        corrupt_replies: sent with a wrong checksum.
        drop_replies: lost.
        stale_replies: carry another sequence number than the request's.
        truncate_replies: cut short, without their newline (the next line completes them).
        drop_requests: requests lost on the way (the board neither sees nor obeys them).

    """

    def __init__(self):
        self.silent = False
        self.flood = 0
        self.flooding = False
        self.garbage = b''
        self.wrong_ack_uv = 0
        self.status_bits = 0
        self.chaos = None
        self.corrupt_replies = 0
        self.drop_replies = 0
        self.stale_replies = 0
        self.truncate_replies = 0
        self.drop_requests = 0
        self.last_seq = 0  # sequence number of the last request answered

    def _take(self, name, chaos_fault, fault):
        """Whether the one-shot fault ``name`` strikes this reply (and use one up)."""
        if fault is not None and chaos_fault == fault:
            return True
        count = getattr(self, name)
        if count > 0:
            setattr(self, name, count - 1)
            return True
        return False

    def _chaos_fault(self):
        if self.chaos is None:
            return None
        rng, probability = self.chaos
        return rng.choice(CHAOS_FAULTS) if rng.random() < probability else None

    def lose_request(self):
        """Whether the request now arriving is lost on the way (then it is not handled)."""
        return self._take('drop_requests', None, None)

    def stale_frames(self, count):
        """``count`` well-formed ``P`` frames whose sequence numbers no request awaits."""
        stale = (self.last_seq + proto.SEQ_MODULO // 2) % proto.SEQ_MODULO
        return b''.join(seal(f'P {(stale + i) % proto.SEQ_MODULO} 0 0') for i in range(count))

    def emit(self, frame_type, fields):
        """Return the bytes of the reply ``frame_type fields``, misbehaving as switched."""
        fault = self._chaos_fault()
        fields = list(fields)
        if fields and frame_type != proto.HELLO:
            self.last_seq = fields[0]
            if self._take('stale_replies', fault, 'stale'):
                fields[0] = (fields[0] + proto.SEQ_MODULO // 2) % proto.SEQ_MODULO
        if frame_type == proto.ACK and (self.wrong_ack_uv or fault == 'wrong_ack'):
            offset = self.wrong_ack_uv or 250_000
            fields[1] += offset if fields[1] + offset <= proto.VALVE_MAX_UV else -offset
        if frame_type in (proto.POSITION, proto.ACK):
            fields[-1] |= self.status_bits or (0x80 if fault == 'status_bits' else 0)
        reply = seal(' '.join([frame_type, *map(str, fields)]))
        if self.silent or self._take('drop_replies', fault, 'drop'):
            return b''
        if self._take('corrupt_replies', fault, 'corrupt'):
            body, _, crc = reply.rstrip(b'\n').rpartition(b'*')
            reply = b'%s*%04X\n' % (body, (int(crc, 16) + 1) % 0x10000)
        if self._take('truncate_replies', fault, 'truncate'):
            reply = reply[:len(reply) // 2]
        if self.flood or fault == 'flood':
            reply = self.stale_frames(self.flood or FLOOD_FRAMES) + reply
        if self.garbage or fault == 'garbage':
            reply = (self.garbage or GARBAGE) + reply
        if fault == 'drop_request':
            self.drop_requests += 1  # the next request is lost
        return reply
