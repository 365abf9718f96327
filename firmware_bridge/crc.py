"""CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor (check value 0x29B1).

binascii.crc_hqx is exactly this polynomial, unreflected, with the initial value passed in, in C.
"""

import binascii


def crc16_ccitt_false(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """Pass a previous result as `crc` to continue over several pieces."""
    return binascii.crc_hqx(data, crc)
