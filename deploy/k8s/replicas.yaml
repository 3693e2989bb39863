# Read replicas: stateless mugshotd processes that follow the writer's
# WatchViews stream into a local database on an emptyDir and serve Classify,
# ListObjects and GetInfo; they refuse writes. Scale with `kubectl scale`.
#
# The Service is headless so that DNS returns every ready replica pod and the
# gRPC client balances per call (a ClusterIP Service would pin each HTTP/2
# connection, and so every call of a client, to one pod):
#   target  dns:///mugshot.<namespace>.svc.cluster.local:50051
#   service config {"loadBalancingConfig": [{"round_robin": {}}]}
apiVersion: v1
kind: Service
metadata:
  name: mugshot
  labels:
    app.kubernetes.io/name: mugshot
    app.kubernetes.io/component: replica
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: mugshot
    app.kubernetes.io/component: replica
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mugshot-replica
  labels:
    app.kubernetes.io/name: mugshot
    app.kubernetes.io/component: replica
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: mugshot
      app.kubernetes.io/component: replica
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: mugshot
        app.kubernetes.io/component: replica
    spec:
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: mugshotd
          image: localhost/mugshot:latest
          imagePullPolicy: IfNotPresent
          args:
            - --replica-of
            - mugshot-writer-0.mugshot-writer:50051
            - --db
            - /data/replica.db
            - --listen
            - 0.0.0.0:50051
            - --workers
            - "2"
            - --shutdown-grace-s
            - "10"
          ports:
            - name: grpc
              containerPort: 50051
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60  # the first sync copies every view
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            timeoutSeconds: 3
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        # A replica's database is a cache of the writer's: rebuilt on start.
        - name: data
          emptyDir:
            sizeLimit: 2Gi
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
