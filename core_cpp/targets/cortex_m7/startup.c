/* Minimal Cortex-M7 startup for processor-in-the-loop runs on QEMU's mps2-an500 (docs/pil.md).
 *
 * Vector table (initial SP + 15 system exceptions; no device interrupts are used), reset:
 * enable the FPU (CP10/CP11 full access) before any floating-point instruction can run, copy
 * .data from its load address, zero .bss, run the C++ static constructors, open newlib's
 * semihosting handles (rdimon), call main() and leave QEMU through semihosting
 * SYS_EXIT_EXTENDED with main's return value as the exit status. Faults print a line and exit
 * with status 3, so a crash can never look like a successful run. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);
extern void __libc_init_array(void);
extern void initialise_monitor_handles(void);

void pil_semihost_exit(int status);
void Reset_Handler(void);
void Fault_Handler(void);
void Default_Handler(void);
void _init(void);
void _fini(void);

/* Semihosting call (ARM semihosting spec v2: BKPT 0xAB on M-profile, r0 = op, r1 = argument). */
static int semihost(int op, const void* arg) {
  register int r0 __asm__("r0") = op;
  register const void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

void pil_semihost_exit(int status) {
  /* SYS_EXIT_EXTENDED (0x20): block {ADP_Stopped_ApplicationExit, status}; QEMU exits with it. */
  const uint32_t block[2] = {0x20026u, (uint32_t)status};
  semihost(0x20, block);
  for (;;) {
  }
}

/* __libc_init_array calls _init (crti.o, not linked with -nostartfiles): nothing to do here. */
void _init(void) {}
void _fini(void) {}

static void reset_c(void) {
  const uint32_t* src = &_sidata;
  for (uint32_t* dst = &_sdata; dst < &_edata;) *dst++ = *src++;
  for (uint32_t* dst = &_sbss; dst < &_ebss;) *dst++ = 0u;
  __libc_init_array();
  initialise_monitor_handles();
  pil_semihost_exit(main());
}

/* Naked so that nothing (no prologue, no FP register save) runs before the FPU is on. */
__attribute__((naked, noreturn)) void Reset_Handler(void) {
  __asm__ volatile(
      "ldr r0, =0xE000ED88\n" /* SCB->CPACR */
      "ldr r1, [r0]\n"
      "orr r1, r1, #(0xF << 20)\n" /* CP10, CP11: full access */
      "str r1, [r0]\n"
      "dsb\n"
      "isb\n"
      "b %0\n" ::"i"(reset_c));
}

void Fault_Handler(void) {
  semihost(0x04, "PIL fault: hard/memory/bus/usage fault\n"); /* SYS_WRITE0 */
  pil_semihost_exit(3);
}

void Default_Handler(void) {
  semihost(0x04, "PIL fault: unexpected exception\n");
  pil_semihost_exit(4);
}

typedef void (*Vector)(void);
__attribute__((section(".isr_vector"), used)) const Vector kVectors[16] = {
    (Vector)(uintptr_t)&_estack, /* initial main stack pointer */
    Reset_Handler,
    Default_Handler, /* NMI */
    Fault_Handler,   /* HardFault */
    Fault_Handler,   /* MemManage */
    Fault_Handler,   /* BusFault */
    Fault_Handler,   /* UsageFault */
    0, 0, 0, 0,
    Default_Handler, /* SVCall */
    Default_Handler, /* DebugMon */
    0,
    Default_Handler, /* PendSV */
    Default_Handler, /* SysTick (not enabled: CSR.TICKINT = 0) */
};
