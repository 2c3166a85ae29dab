/**
 * @file semihost.h
 * @brief The two ARM semihosting calls the test image needs: write a string, exit with a status.
 *
 * Semihosting traps into the debugger (here QEMU with -semihosting-config enable=on) through
 * BKPT 0xAB. On a board without a debugger attached the BKPT escalates to a HardFault (lockup):
 * semihosting is for test images only, never for a production build.
 */
#ifndef FW_SEMIHOST_H
#define FW_SEMIHOST_H

/** Write a NUL-terminated string to the debugger's console (SYS_WRITE0). */
void semihost_write0(const char *s);

/**
 * @brief End the program with an exit status for the host (SYS_EXIT_EXTENDED).
 *
 * Falls back to SYS_EXIT (status 0 or 1 only) on a debugger without semihosting v2.
 */
void semihost_exit(int status) __attribute__((noreturn));

#endif /* FW_SEMIHOST_H */
