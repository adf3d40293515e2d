// VM pause probe (docs/faults-campaign.md, "Host stalls on this VM"): two
// SCHED_FIFO threads, pinned one per CPU, mlockall, sleeping to absolute 1 ms
// deadlines; prints every wake-up later than THRESHOLD_US with its
// CLOCK_MONOTONIC time, so that pauses of the whole VM (both CPUs late at
// once, at a fixed phase) can be told from in-guest preemption.
//   gcc -O2 -pthread -o /tmp/vm-pause-probe benches/vm-pause-probe.c
//   /tmp/vm-pause-probe THRESHOLD_US DURATION_S FIFO_PRIORITY   # e.g. 1000 20 90
#define _GNU_SOURCE
#include <pthread.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <sys/mman.h>
static long thr_ns; static double dur_s; static int prio;
typedef struct { int cpu; long n; long late; long ev_t[100000]; long ev_l[100000]; int nev; } st_t;
static st_t S[2];
static long now(void){struct timespec t;clock_gettime(CLOCK_MONOTONIC,&t);return t.tv_sec*1000000000L+t.tv_nsec;}
static void* run(void*a){st_t*s=a;cpu_set_t c;CPU_ZERO(&c);CPU_SET(s->cpu,&c);pthread_setaffinity_np(pthread_self(),sizeof c,&c);
 if(prio>0){struct sched_param p={.sched_priority=prio};pthread_setschedparam(pthread_self(),SCHED_FIFO,&p);}
 long t=now()+1000000, end=t+(long)(dur_s*1e9);
 while(t<end){struct timespec d={t/1000000000L,t%1000000000L};clock_nanosleep(CLOCK_MONOTONIC,TIMER_ABSTIME,&d,0);
  long l=now()-t; s->n++; if(l>thr_ns && s->nev<100000){s->ev_t[s->nev]=t;s->ev_l[s->nev]=l;s->nev++;}
  t+=1000000; if(now()>t) t=now()+1000000-(now()%1000000);}
 return 0;}
int main(int argc,char**argv){thr_ns=atol(argv[1])*1000;dur_s=atof(argv[2]);prio=atoi(argv[3]);mlockall(MCL_CURRENT|MCL_FUTURE);
 pthread_t th[2];for(int i=0;i<2;i++){S[i].cpu=i;pthread_create(&th[i],0,run,&S[i]);}for(int i=0;i<2;i++)pthread_join(th[i],0);
 for(int i=0;i<2;i++){printf("cpu%d wakes %ld late>%ldus %d\n",i,S[i].n,thr_ns/1000,S[i].nev);}
 for(int i=0;i<2;i++)for(int k=0;k<S[i].nev;k++)printf("E %d %.6f %.3f\n",i,S[i].ev_t[k]*1e-9,S[i].ev_l[k]*1e-6);
 return 0;}
