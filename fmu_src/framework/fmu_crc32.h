/* The CRC-32 of serialised FMU states, shared by the framework (fmu_state.c) and the pythonfmu
 * status shim (fmu_src/pythonfmu_shim): one implementation, not two copies (internal header). */
#ifndef FMU_CRC32_H
#define FMU_CRC32_H

#include <stddef.h>
#include <stdint.h>

/* CRC-32 of IEEE 802.3 (reflected polynomial 0xEDB88320, initial value and final xor
 * 0xFFFFFFFF: zlib.crc32), bit by bit: a state is a few hundred bytes. It detects every burst
 * error of up to 32 bits, so every single-bit flip of a byte string is refused. `crc` is the
 * CRC of the bytes before `data` (0 for none): as with zlib, the CRC of a + b is
 * fmu_crc32(fmu_crc32(0, a, na), b, nb). */
static inline uint32_t fmu_crc32(uint32_t crc, const unsigned char *data, size_t n) {
    size_t i;
    int bit;
    crc ^= 0xFFFFFFFFu;
    for (i = 0; i < n; i++) {
        crc ^= (uint32_t)data[i];
        for (bit = 0; bit < 8; bit++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xFFFFFFFFu;
}

#endif /* FMU_CRC32_H */
